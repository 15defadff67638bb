//! What every live feedback display shows besides the scores themselves: the daemon's
//! health, the legs shown, the last steps, and a stance's first peak while the foot is down. Shared by the operator console
//! ([`crate::live::console`]) and the patient screen ([`crate::live::screen`]); knows nothing of how
//! either draws.

use std::collections::VecDeque;
use std::time::Duration;

use genu_schemas::{FirstPeakEvent, Leg, StepEvent};

use crate::feedback::scoring::{FeedbackState, StepFeedback};

/// Steps per leg a display keeps: the patient screen's strip shows them all, the console's
/// the last [`crate::live::console::STRIP_STEPS`].
pub const RECENT_STEPS: usize = 20;

/// genud reports its status every second; two missed reports mean it is not there.
pub const NO_DAEMON_AFTER: Duration = Duration::from_secs(2);

/// A walking subject lands a step on each leg about every second; this long without one
/// means the plates or the pose stream stopped, not that the subject paused between steps.
pub const STALE_AFTER: Duration = Duration::from_secs(5);

/// A stance's first peak against the leg's baseline, before its step comes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarlyPeak {
    /// The leg.
    pub leg: Leg,
    /// The index its step will have.
    pub step_index: u64,
    /// The first-peak medial force, N.
    pub value_n: f64,
    /// Share of baseline, %.
    pub pct_of_baseline: f64,
    /// Change against baseline, %.
    pub change_pct: f64,
    /// Whether it reaches the target.
    pub on_target: bool,
}

impl EarlyPeak {
    /// `e` as `state` scores it early (`FeedbackState::preview_first_peak`), if it can.
    pub fn of(state: &FeedbackState, e: &FirstPeakEvent) -> Option<EarlyPeak> {
        let (pct_of_baseline, change_pct, on_target) = state.preview_first_peak(e)?;
        Some(EarlyPeak {
            leg: Leg::from_index(e.leg)?,
            step_index: e.step_index,
            value_n: e.peak1_medial_n,
            pct_of_baseline,
            change_pct,
            on_target,
        })
    }

    /// One line for people: leg, step, value, share and verdict.
    pub fn text(&self) -> String {
        format!(
            "{} #{}  first peak {:.0} N, foot down  {:.1} % of baseline  {:+.1} %  {}",
            self.leg.name(),
            self.step_index,
            self.value_n,
            self.pct_of_baseline,
            self.change_pct,
            if self.on_target {
                "ON TARGET"
            } else {
                "off target"
            }
        )
    }
}

/// What the console shows of the daemon's health.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Connection {
    /// No status from genud within [`NO_DAEMON_AFTER`].
    NoDaemon,
    /// genud reports, but no step arrived within [`STALE_AFTER`].
    DataStale,
    /// genud reports and steps arrive.
    Alive,
}

impl Connection {
    /// The state from the age of the last status report and of the last step (`None`:
    /// none yet; for steps, counted from the console's start).
    pub fn from_ages(status_age: Option<Duration>, step_age: Duration) -> Connection {
        match status_age {
            None => Connection::NoDaemon,
            Some(age) if age > NO_DAEMON_AFTER => Connection::NoDaemon,
            Some(_) if step_age > STALE_AFTER => Connection::DataStale,
            Some(_) => Connection::Alive,
        }
    }

    /// Name for display.
    pub fn name(self) -> &'static str {
        match self {
            Connection::NoDaemon => "no daemon",
            Connection::DataStale => "data stale",
            Connection::Alive => "alive",
        }
    }

    /// A short machine-readable name (`alive`, `stale`, `no-daemon`), as the patient
    /// screen's page tags its badge.
    pub fn key(self) -> &'static str {
        match self {
            Connection::NoDaemon => "no-daemon",
            Connection::DataStale => "stale",
            Connection::Alive => "alive",
        }
    }
}

/// Which legs the console shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegsShown {
    /// The right leg only.
    Right,
    /// The left leg only.
    Left,
    /// Both legs.
    Both,
}

impl LegsShown {
    /// The next choice, as `l` cycles: right, left, both.
    pub fn next(self) -> LegsShown {
        match self {
            LegsShown::Right => LegsShown::Left,
            LegsShown::Left => LegsShown::Both,
            LegsShown::Both => LegsShown::Right,
        }
    }

    /// True when `leg` is shown.
    pub fn shows(self, leg: Leg) -> bool {
        matches!(
            (self, leg),
            (LegsShown::Both, _) | (LegsShown::Right, Leg::Right) | (LegsShown::Left, Leg::Left)
        )
    }

    /// Name for display.
    pub fn name(self) -> &'static str {
        match self {
            LegsShown::Right => "right",
            LegsShown::Left => "left",
            LegsShown::Both => "both",
        }
    }
}

/// One step as a display shows it: its feedback and the forces beside the metric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepView {
    /// The step's feedback.
    pub feedback: StepFeedback,
    /// Peak knee adduction moment, N·m.
    pub peak_kam_nm: f64,
    /// First peak of total contact force, N.
    pub peak1_total_n: f64,
    /// First peak of medial contact force, N.
    pub peak1_medial_n: f64,
}

impl StepView {
    /// The view of `step`, read as `feedback`.
    pub fn new(feedback: StepFeedback, step: &StepEvent) -> StepView {
        StepView {
            feedback,
            peak_kam_nm: step.peak_kam_nm,
            peak1_total_n: step.peak1_total_n,
            peak1_medial_n: step.peak1_medial_n,
        }
    }
}

/// Each leg's last [`RECENT_STEPS`] steps, and the last step of either leg.
#[derive(Debug, Clone, Default)]
pub struct RecentSteps {
    legs: [VecDeque<StepView>; 2],
    last: Option<StepView>,
}

impl RecentSteps {
    /// Remembers a step.
    pub fn push(&mut self, step: StepView) {
        let strip = &mut self.legs[step.feedback.leg.index()];
        if strip.len() == RECENT_STEPS {
            strip.pop_front();
        }
        strip.push_back(step);
        self.last = Some(step);
    }

    /// Forgets every step (their numbers belong to another metric once it changes).
    pub fn clear(&mut self) {
        *self = RecentSteps::default();
    }

    /// The leg's last `n` steps (at most [`RECENT_STEPS`]), oldest first.
    pub fn last(&self, leg: Leg, n: usize) -> impl Iterator<Item = &StepView> {
        let strip = &self.legs[leg.index()];
        strip.iter().skip(strip.len().saturating_sub(n))
    }

    /// The newest step among `legs`.
    pub fn last_shown(&self, legs: LegsShown) -> Option<StepView> {
        match legs {
            LegsShown::Both => self.last,
            LegsShown::Right => self.legs[0].back().copied(),
            LegsShown::Left => self.legs[1].back().copied(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_connection_state_follows_the_ages_of_status_and_steps() {
        let s = Duration::from_secs;
        assert_eq!(Connection::from_ages(None, s(0)), Connection::NoDaemon);
        assert_eq!(
            Connection::from_ages(Some(s(3)), s(0)),
            Connection::NoDaemon
        );
        assert_eq!(
            Connection::from_ages(Some(s(1)), s(6)),
            Connection::DataStale
        );
        assert_eq!(Connection::from_ages(Some(s(1)), s(1)), Connection::Alive);
    }
}
