//! `genu feedback`: on a terminal, the operator console (`genu_client::live::console`, drawn with
//! ratatui); otherwise, or with `--plain`, one line per step: the chosen metric against the
//! leg's baseline, whether the step meets the retraining target, the running success rate,
//! and why a step was not scored.
//!
//! This is the imperative shell: it reads IPC, the clock and the keyboard, and hands the
//! console a view-model to draw.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::Context;

use genu_client::feedback::scoring::{
    Exclusion, FeedbackState, StepFeedback, SubjectFile, Verdict,
};
use genu_client::live::console::{
    self, Action, Connection, ConsoleView, EarlyPeak, LegsShown, RecentSteps, StepView,
};
use genu_schemas::ports::{IpcError, Session};
use genu_schemas::{DaemonStatus, FirstPeakEvent, StepEvent, flags};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};

use super::displays::{self, StepsLog};
use crate::cli::FeedbackArgs;

/// A feedback line, as `--plain` prints it.
pub fn line(f: &StepFeedback, state: &FeedbackState) -> String {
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
            format!(
                "{leg}  {value:8.1} {unit}  {pct_of_baseline:5.1} % of baseline {:.1}  {change_pct:+6.1} %  {verdict}  {on}/{of} on target",
                baseline.mean
            )
        }
    }
}

pub fn run(args: FeedbackArgs) -> anyhow::Result<()> {
    if !args.plain && std::io::stdout().is_terminal() {
        run_console(args)
    } else {
        run_plain(args)
    }
}

fn excluded_summary(state: &FeedbackState) -> String {
    let excluded: Vec<String> = Exclusion::ALL
        .iter()
        .map(|r| format!("{} {}", r.name(), state.excluded(*r)))
        .collect();
    format!("excluded steps: {}", excluded.join(", "))
}

/// How long the plain log waits for a step or a first peak before it looks again: a first
/// peak is printed while the foot is down.
const PLAIN_POLL: Duration = Duration::from_millis(20);

fn run_plain(args: FeedbackArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.live.prefix, "genu-feedback")?;
    let steps = session.inbox::<StepEvent>(16, 0)?;
    let first_peaks = session.inbox::<FirstPeakEvent>(16, 0)?;
    let mut log = StepsLog::create(&args.live, "feedback")?;
    let (mut state, mut subject) = displays::initial_state(&args.live)?;
    let mut stdout = std::io::stdout().lock();
    writeln!(
        stdout,
        "feedback: {} per step, baseline {} clean steps per leg{}, target {:+} % against baseline",
        state.metric().name(),
        args.live.scoring.baseline_steps,
        if subject.is_some() {
            " (from the subject file)"
        } else {
            ""
        },
        args.live.scoring.target
    )?;
    let started = Instant::now();
    loop {
        while let Some(e) = first_peaks.try_next()? {
            if let Some(early) = EarlyPeak::of(&state, &e) {
                writeln!(stdout, "{}", early.text())?;
            }
        }
        while let Some(step) = steps.try_next()? {
            StepsLog::write(&mut log, &step)?;
            let had_baseline = *state.baseline();
            if let Some(f) = state.on_step(&step) {
                writeln!(stdout, "{}", line(&f, &state))?;
            }
            if let Some(path) = &args.live.subject
                && *state.baseline() != had_baseline
            {
                displays::save_subject(path, &mut subject, state.baseline(), None)?;
                writeln!(stdout, "baseline saved to {}", path.display())?;
            }
        }
        let done = displays::time_is_up(&args.live, started) || session.interrupted();
        if done {
            break;
        }
        match steps.wait(PLAIN_POLL) {
            Ok(()) => {}
            Err(IpcError::Interrupted) => break,
            Err(e) => return Err(e.into()),
        }
    }
    writeln!(stdout, "{}", excluded_summary(&state))?;
    Ok(())
}

/// How long the console waits for a key before it looks for steps and status again: short
/// enough that a step shows well within its swing phase.
const KEY_POLL: Duration = Duration::from_millis(50);

/// The console's own state beside the feedback logic's.
struct Console {
    state: FeedbackState,
    subject: Option<SubjectFile>,
    recent: RecentSteps,
    legs: LegsShown,
    message: Option<String>,
    /// `--steps-out`.
    log: Option<StepsLog>,
    /// The newest stance's first peak while its step has not come.
    early: Option<EarlyPeak>,
}

impl Console {
    /// Writes the baselines to the subject file, if there is one, and says what happened.
    fn save(&mut self, args: &FeedbackArgs) {
        let Some(path) = &args.live.subject else {
            self.message = Some("no subject file: start with --subject FILE to save".into());
            return;
        };
        let saved = displays::save_subject(path, &mut self.subject, self.state.baseline(), None);
        self.message = Some(match saved {
            Ok(()) => format!("baseline saved to {}", path.display()),
            // The session goes on: the therapist can fix the path's directory and press s.
            Err(e) => format!("not saved: {e:#}"),
        });
    }

    /// Does what a key asked; false to quit.
    fn apply(&mut self, action: Action, args: &FeedbackArgs) -> bool {
        match action {
            Action::CaptureBaseline => {
                self.state.capture_baseline();
                self.message = Some(format!(
                    "capturing a new baseline from the next {} clean steps per leg",
                    self.state.baseline_steps()
                ));
            }
            Action::TargetDown => {
                let t = self.state.target_change_pct() - 1.0;
                self.state.set_target_change_pct(t);
            }
            Action::TargetUp => {
                let t = self.state.target_change_pct() + 1.0;
                self.state.set_target_change_pct(t);
            }
            Action::NextMetric => {
                self.state.set_metric(self.state.metric().next());
                // The strips' numbers are of the old metric.
                self.recent.clear();
                self.message = Some(format!("now feeding back {}", self.state.metric().name()));
            }
            Action::NextLegs => self.legs = self.legs.next(),
            Action::Save => self.save(args),
            Action::Quit => return false,
        }
        true
    }
}

/// The next key's action, waiting up to `timeout` for one.
fn next_action(timeout: Duration) -> anyhow::Result<Option<Action>> {
    if !event::poll(timeout).context("reading the keyboard")? {
        return Ok(None);
    }
    Ok(match event::read().context("reading the keyboard")? {
        Event::Key(k) if k.kind == KeyEventKind::Press => match k.code {
            KeyCode::Char(c) => Action::of_key(c, k.modifiers.contains(KeyModifiers::CONTROL)),
            _ => None,
        },
        _ => None,
    })
}

fn run_console(args: FeedbackArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.live.prefix, "genu-feedback")?;
    let steps = session.inbox::<StepEvent>(16, 0)?;
    let status = session
        .inbox::<DaemonStatus>(4, 1)
        .context("cannot subscribe to status")?;
    let (state, subject) = displays::initial_state(&args.live)?;
    let message = subject
        .as_ref()
        .and(args.live.subject.as_ref())
        .map(|p| format!("baselines from {}", p.display()));
    let mut console = Console {
        state,
        subject,
        recent: RecentSteps::default(),
        legs: LegsShown::Both,
        message,
        log: StepsLog::create(&args.live, "feedback")?,
        early: None,
    };
    let first_peaks = session.inbox::<FirstPeakEvent>(16, 0)?;
    // Raw mode and the alternate screen; ratatui's panic hook restores them on a panic.
    let mut terminal = ratatui::try_init().context("cannot set up the terminal")?;
    let result = console_loop(
        &mut console,
        &mut terminal,
        &session,
        (&steps, &first_peaks),
        &status,
        &args,
    );
    // Restore before reporting, so an error lands on the normal screen; the loop's error,
    // if any, says more than a failed restore.
    let restored = ratatui::try_restore().context("cannot restore the terminal");
    result?;
    restored?;
    println!("{}", excluded_summary(&console.state));
    Ok(())
}

fn console_loop(
    console: &mut Console,
    terminal: &mut ratatui::DefaultTerminal,
    session: &Session,
    (steps, first_peaks): (
        &genu_schemas::ports::Inbox<StepEvent>,
        &genu_schemas::ports::Inbox<FirstPeakEvent>,
    ),
    status: &genu_schemas::ports::Inbox<DaemonStatus>,
    args: &FeedbackArgs,
) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut last_status: Option<Instant> = None;
    // No step yet counts from the start, so a daemon without data reads as stale.
    let mut last_step = started;
    loop {
        while status.try_next()?.is_some() {
            last_status = Some(Instant::now());
        }
        while let Some(e) = first_peaks.try_next()? {
            console.early = EarlyPeak::of(&console.state, &e);
        }
        while let Some(step) = steps.try_next()? {
            if console
                .early
                .is_some_and(|e| e.leg as u32 == step.leg && e.step_index <= step.step_index)
            {
                console.early = None;
            }
            StepsLog::write(&mut console.log, &step)?;
            last_step = Instant::now();
            let had_baseline = *console.state.baseline();
            if let Some(f) = console.state.on_step(&step) {
                console.recent.push(StepView::new(f, &step));
            }
            // As in --plain, a baseline captured in the session goes to the subject file.
            if args.live.subject.is_some() && *console.state.baseline() != had_baseline {
                console.save(args);
            }
        }
        let connection =
            Connection::from_ages(last_status.map(|t| t.elapsed()), last_step.elapsed());
        let view = ConsoleView::new(
            &console.state,
            &console.recent,
            console.legs,
            connection,
            &args.live.prefix,
            console.message.clone(),
        )
        .with_early(console.early);
        terminal
            .draw(|f| console::draw(&view, f))
            .context("drawing the console")?;
        let done = displays::time_is_up(&args.live, started) || session.interrupted();
        if done {
            return Ok(());
        }
        if let Some(action) = next_action(KEY_POLL)?
            && !console.apply(action, args)
        {
            return Ok(());
        }
    }
}
