//! `genu feedback`: one line per step, the chosen metric against the leg's baseline, whether
//! the step meets the retraining target, the running success rate, and why a step was not
//! scored.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::Context;

use genu_client::feedback::{Exclusion, FeedbackState, Metric, StepFeedback, SubjectFile, Verdict};
use genu_schemas::ports::{IpcError, Session};
use genu_schemas::{StepEvent, flags};

use crate::cli::{FeedbackArgs, MetricArg};

pub fn metric(m: MetricArg) -> Metric {
    match m {
        MetricArg::FirstPeak => Metric::FirstPeak,
        MetricArg::SecondPeak => Metric::SecondPeak,
        MetricArg::Impulse => Metric::Impulse,
        MetricArg::Kam => Metric::Kam,
        MetricArg::FirstPeakTotal => Metric::FirstPeakTotal,
    }
}

/// A feedback line. `fancy` adds colour and a bar of the change.
pub fn line(f: &StepFeedback, state: &FeedbackState, fancy: bool) -> String {
    let leg = format!("{:>5} #{:<3}", f.leg.name(), f.step_index);
    let unit = state.metric().unit();
    let value = f.value;
    match f.verdict {
        Verdict::Calibrating { done, needed } => {
            format!("{leg}  {value:8.1} {unit}  baseline {done}/{needed}")
        }
        Verdict::Excluded(reason) => format!(
            "{leg}  step not scored ({}): {}",
            reason.name(),
            flags::describe(f.quality)
        ),
        Verdict::Scored {
            baseline,
            pct_of_baseline,
            change_pct,
            on_target,
        } => {
            let verdict = if on_target { "on target" } else { "off target" };
            let (on, of) = state.success(f.leg);
            let head = format!(
                "{leg}  {value:8.1} {unit}  {pct_of_baseline:5.1} % of baseline {:.1}",
                baseline.mean
            );
            if fancy {
                let bars = ((change_pct.abs() / 2.0).round() as usize).min(25);
                let bar = if change_pct < 0.0 {
                    "▼".repeat(bars)
                } else {
                    "▲".repeat(bars)
                };
                let colour = if on_target { "\x1b[32m" } else { "\x1b[31m" };
                format!(
                    "{head}  {colour}{change_pct:+6.1} % {verdict}\x1b[0m  {bar}  {on}/{of} on target"
                )
            } else {
                format!("{head}  {change_pct:+6.1} %  {verdict}  {on}/{of} on target")
            }
        }
    }
}

/// The session's state, from the subject file's baselines when there is one.
fn initial_state(args: &FeedbackArgs) -> anyhow::Result<(FeedbackState, Option<SubjectFile>)> {
    let state = FeedbackState::new(metric(args.metric), args.baseline_steps, args.target);
    let Some(path) = args.subject.as_deref().filter(|p| p.exists()) else {
        return Ok((state, None));
    };
    let file = SubjectFile::load(path)?;
    Ok((state.with_baseline(file.baseline), Some(file)))
}

pub fn run(args: FeedbackArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.prefix, "genu-feedback")?;
    let steps = session.inbox::<StepEvent>(16, 0)?;
    let (mut state, mut subject) = initial_state(&args)?;
    let fancy = !args.plain && std::io::stdout().is_terminal();
    let mut stdout = std::io::stdout().lock();
    writeln!(
        stdout,
        "feedback: {} per step, baseline {} clean steps per leg{}, target {:+} % against baseline",
        state.metric().name(),
        args.baseline_steps,
        if subject.is_some() {
            " (from the subject file)"
        } else {
            ""
        },
        args.target
    )?;
    let started = Instant::now();
    loop {
        while let Some(step) = steps.try_next()? {
            let had_baseline = *state.baseline();
            if let Some(f) = state.on_step(&step) {
                writeln!(stdout, "{}", line(&f, &state, fancy))?;
            }
            if let Some(path) = &args.subject
                && *state.baseline() != had_baseline
            {
                let file = subject.get_or_insert_with(SubjectFile::default);
                file.baseline = *state.baseline();
                file.save(path)
                    .with_context(|| "saving the baseline to the subject file")?;
                writeln!(stdout, "baseline saved to {}", path.display())?;
            }
        }
        let done = args
            .seconds
            .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
            || session.interrupted();
        if done {
            break;
        }
        match steps.wait(Duration::from_millis(100)) {
            Ok(()) => {}
            Err(IpcError::Interrupted) => break,
            Err(e) => return Err(e.into()),
        }
    }
    let excluded: Vec<String> = Exclusion::ALL
        .iter()
        .map(|r| format!("{} {}", r.name(), state.excluded(*r)))
        .collect();
    writeln!(stdout, "excluded steps: {}", excluded.join(", "))?;
    Ok(())
}
