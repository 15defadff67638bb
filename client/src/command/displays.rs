//! What `genu feedback` and `genu screen` do alike around the feedback logic: start from the
//! subject file, write the session's steps.csv as steps arrive, and save a baseline captured
//! in the session back to the subject file.

use std::io::Write;
use std::path::Path;

use anyhow::Context;

use genu_client::feedback::scoring::{
    BaselineStance, FeedbackState, LegBaseline, Metric, SubjectFile,
};
use genu_client::formats::csv;
use genu_schemas::StepEvent;

use crate::cli::{LiveArgs, MetricArg};

pub fn metric(m: MetricArg) -> Metric {
    match m {
        MetricArg::FirstPeak => Metric::FirstPeak,
        MetricArg::SecondPeak => Metric::SecondPeak,
        MetricArg::Impulse => Metric::Impulse,
        MetricArg::Kam => Metric::Kam,
        MetricArg::FirstPeakTotal => Metric::FirstPeakTotal,
    }
}

/// The session's scoring state, and the subject file when one exists (its baselines then
/// seed the state).
pub fn initial_state(args: &LiveArgs) -> anyhow::Result<(FeedbackState, Option<SubjectFile>)> {
    let state = FeedbackState::new(
        metric(args.scoring.metric),
        args.scoring.baseline_steps,
        args.scoring.target,
    );
    let Some(path) = args.subject.as_deref().filter(|p| p.exists()) else {
        return Ok((state, None));
    };
    let file = SubjectFile::load(path)?;
    Ok((state.with_baseline(file.baseline), Some(file)))
}

/// Writes the session's baselines (and baseline stances, when the caller has them) to the
/// subject file, keeping what else it holds.
pub fn save_subject(
    path: &Path,
    subject: &mut Option<SubjectFile>,
    baseline: &[LegBaseline; 2],
    stance: Option<&[Option<BaselineStance>; 2]>,
) -> anyhow::Result<()> {
    let file = subject.get_or_insert_with(SubjectFile::default);
    file.baseline = *baseline;
    if let Some(stance) = stance {
        file.stance = stance.clone();
    }
    file.save(path)
        .context("saving the baseline to the subject file")
}

/// The session's steps.csv (`--steps-out`), each row flushed as its step arrives.
pub struct StepsLog(std::io::BufWriter<std::fs::File>);

impl StepsLog {
    /// Starts the file, if the session asked for one; `verb` names the writer in its header.
    pub fn create(args: &LiveArgs, verb: &str) -> anyhow::Result<Option<StepsLog>> {
        let Some(path) = &args.steps_out else {
            return Ok(None);
        };
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut out = std::io::BufWriter::new(file);
        let header = [
            ("genu", format!("{verb} {}", env!("CARGO_PKG_VERSION"))),
            ("prefix", args.prefix.clone()),
            (
                "t_s",
                "plate frame t_ns in seconds (CLOCK_MONOTONIC at acquisition)".to_string(),
            ),
        ];
        csv::start_steps(&mut out, &header)?;
        out.flush()?;
        Ok(Some(StepsLog(out)))
    }

    /// Appends a step, if there is a log.
    pub fn write(log: &mut Option<StepsLog>, step: &StepEvent) -> anyhow::Result<()> {
        if let Some(StepsLog(out)) = log {
            csv::write_step(out, step, |ns| ns as f64 * 1e-9)?;
            out.flush()?;
        }
        Ok(())
    }
}

/// True once the session's `--seconds` have run out.
pub fn time_is_up(args: &LiveArgs, started: std::time::Instant) -> bool {
    args.seconds
        .is_some_and(|s| started.elapsed().as_secs_f64() >= s)
}
