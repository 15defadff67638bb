//! The operator console of `genu feedback`: a view-model built from [`FeedbackState`] and the
//! last steps, and a pure function that draws it with ratatui.
//!
//! Functional core: nothing here reads the clock, the terminal or IPC. The command's loop
//! (the shell) feeds steps and status ages in, turns keys into [`Action`]s and hands
//! [`ConsoleView`]s to [`draw`], so the rendering is testable on ratatui's `TestBackend`.

use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph};

use genu_schemas::Leg;

use crate::feedback::scoring::{
    Exclusion, FeedbackState, Metric, SUCCESS_WINDOW, StepFeedback, Verdict, reaches_target,
};
pub use crate::live::display::{Connection, EarlyPeak, LegsShown, RecentSteps, StepView};

/// Steps per leg each strip shows.
pub const STRIP_STEPS: usize = 10;

/// What a key asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// `b`: capture a new baseline.
    CaptureBaseline,
    /// `t`: target down by 1 percentage point.
    TargetDown,
    /// `T`: target up by 1 percentage point.
    TargetUp,
    /// `m`: next metric.
    NextMetric,
    /// `l`: next choice of legs shown.
    NextLegs,
    /// `s`: save the subject file.
    Save,
    /// `q` or Ctrl-C.
    Quit,
}

impl Action {
    /// The action of a typed character, with Ctrl held or not.
    pub fn of_key(c: char, ctrl: bool) -> Option<Action> {
        match (c, ctrl) {
            ('c', true) => Some(Action::Quit),
            (_, true) => None,
            ('b', _) => Some(Action::CaptureBaseline),
            ('t', _) => Some(Action::TargetDown),
            ('T', _) => Some(Action::TargetUp),
            ('m', _) => Some(Action::NextMetric),
            ('l', _) => Some(Action::NextLegs),
            ('s', _) => Some(Action::Save),
            ('q', _) => Some(Action::Quit),
            _ => None,
        }
    }
}

/// Everything the console draws; [`draw`] reads nothing else.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsoleView {
    /// The metric fed back.
    pub metric: Metric,
    /// The target, a signed change against baseline, %.
    pub target_change_pct: f64,
    /// Baseline steps each leg needs.
    pub baseline_steps: usize,
    /// The newest step of the legs shown.
    pub current: Option<StepView>,
    /// The legs shown and each one's last steps, oldest first.
    pub strips: Vec<(Leg, Vec<StepView>)>,
    /// Each shown leg's on-target and scored steps among its last [`SUCCESS_WINDOW`].
    pub success: Vec<(Leg, usize, usize)>,
    /// Steps excluded so far, by reason, in [`Exclusion::ALL`] order.
    pub excluded: [(Exclusion, u64); 4],
    /// The legs shown.
    pub legs: LegsShown,
    /// The daemon's health.
    pub connection: Connection,
    /// The domain prefix, named when no daemon answers.
    pub prefix: String,
    /// The last thing the console has to say (saved, not saved, why).
    pub message: Option<String>,
    /// A stance's first peak, scored while the foot is still down.
    pub early: Option<EarlyPeak>,
}

impl ConsoleView {
    /// The view of a session.
    pub fn new(
        state: &FeedbackState,
        recent: &RecentSteps,
        legs: LegsShown,
        connection: Connection,
        prefix: &str,
        message: Option<String>,
    ) -> ConsoleView {
        let shown: Vec<Leg> = Leg::BOTH.into_iter().filter(|l| legs.shows(*l)).collect();
        ConsoleView {
            metric: state.metric(),
            target_change_pct: state.target_change_pct(),
            baseline_steps: state.baseline_steps(),
            current: recent.last_shown(legs),
            strips: shown
                .iter()
                .map(|l| (*l, recent.last(*l, STRIP_STEPS).copied().collect()))
                .collect(),
            success: shown
                .iter()
                .map(|l| {
                    let (on, of) = state.success(*l);
                    (*l, on, of)
                })
                .collect(),
            excluded: Exclusion::ALL.map(|r| (r, state.excluded(r))),
            legs,
            connection,
            prefix: prefix.to_string(),
            message,
            early: None,
        }
    }

    /// The view with a stance's early first peak shown above the last step.
    pub fn with_early(mut self, early: Option<EarlyPeak>) -> ConsoleView {
        self.early = early.filter(|e| self.legs.shows(e.leg));
        self
    }

    /// True when a step `pct_of_baseline` % of baseline is on target.
    fn in_band(&self, pct_of_baseline: f64) -> bool {
        reaches_target(self.target_change_pct, pct_of_baseline - 100.0)
    }
}

/// The estimator genud runs, as docs/cli.md names it.
const ESTIMATOR: &str = "static optimisation, point contact";

/// The scale under the current step spans this share of baseline, %.
const SCALE_PCT: (f64, f64) = (50.0, 150.0);

fn connection_colour(c: Connection) -> Color {
    match c {
        Connection::NoDaemon => Color::Red,
        Connection::DataStale => Color::Yellow,
        Connection::Alive => Color::Green,
    }
}

const ON: Color = Color::Green;
const OFF: Color = Color::Red;
const EXCLUDED: Color = Color::Yellow;
const CALIBRATING: Color = Color::Cyan;

/// Draws the console into the whole frame.
pub fn draw(view: &ConsoleView, frame: &mut Frame) {
    let area = frame.area();
    let title = Line::from(vec![
        Span::raw(" genu feedback · "),
        Span::styled(
            view.connection.name(),
            Style::new()
                .fg(connection_colour(view.connection))
                .add_modifier(Modifier::BOLD),
        ),
        Span::raw(" "),
    ]);
    let block = Block::bordered().title(title);
    let inner = block.inner(area);
    frame.render_widget(block, area);

    let rows = Layout::vertical([
        Constraint::Length(3), // metric, estimator, target
        Constraint::Length(1),
        Constraint::Length(1), // current step
        Constraint::Length(1), // marker
        Constraint::Length(1), // band
        Constraint::Length(1), // scale labels
        Constraint::Length(1),
        Constraint::Length(3), // strips
        Constraint::Length(1), // success
        Constraint::Length(1), // forces
        Constraint::Length(1), // excluded
        Constraint::Min(0),
        Constraint::Length(1), // message
        Constraint::Length(1), // keys
    ])
    .split(inner);

    frame.render_widget(Paragraph::new(settings_lines(view)), rows[0]);
    if let Some(e) = view
        .early
        .filter(|_| view.connection != Connection::NoDaemon)
    {
        let colour = if e.on_target { ON } else { OFF };
        let line = Span::styled(
            e.text(),
            Style::new().fg(colour).add_modifier(Modifier::BOLD),
        );
        frame.render_widget(Paragraph::new(line), rows[1]);
    }
    frame.render_widget(Paragraph::new(current_line(view)), rows[2]);
    draw_scale(view, frame, rows[3], rows[4], rows[5]);
    frame.render_widget(Paragraph::new(strip_lines(view)), rows[7]);
    frame.render_widget(Paragraph::new(success_line(view)), rows[8]);
    frame.render_widget(Paragraph::new(forces_line(view)), rows[9]);
    frame.render_widget(Paragraph::new(excluded_line(view)), rows[10]);
    if let Some(m) = &view.message {
        frame.render_widget(Paragraph::new(m.as_str()), rows[12]);
    }
    let keys = "b baseline · t/T target −/+1 · m metric · l legs · s save · q quit";
    frame.render_widget(
        Paragraph::new(Span::styled(keys, Style::new().fg(Color::DarkGray))),
        rows[13],
    );
}

fn settings_lines(view: &ConsoleView) -> Vec<Line<'static>> {
    let m = view.metric;
    let t = view.target_change_pct;
    let band = if t <= 0.0 { "≤" } else { "≥" };
    vec![
        Line::from(format!("metric     {}, {}", m.name(), m.unit())),
        Line::from(format!("estimator  {ESTIMATOR}")),
        Line::from(format!(
            "target     {t:+.0} % against baseline (on target at {band} {:.0} %) · legs {}",
            100.0 + t,
            view.legs.name()
        )),
    ]
}

fn current_line(view: &ConsoleView) -> Line<'static> {
    if view.connection == Connection::NoDaemon {
        return Line::from(Span::styled(
            format!(
                "no daemon: no status from genud on prefix {} — is it running?",
                view.prefix
            ),
            Style::new().fg(connection_colour(Connection::NoDaemon)),
        ));
    }
    let Some(s) = view.current else {
        return Line::from("waiting for the first step");
    };
    let f = s.feedback;
    let head = format!(
        "{} #{}  {:.1} {}  ",
        f.leg.name(),
        f.step_index,
        f.value,
        view.metric.unit()
    );
    let tail = match f.verdict {
        Verdict::Calibrating { done, needed } => Span::styled(
            format!("baseline {done}/{needed}"),
            Style::new().fg(CALIBRATING),
        ),
        Verdict::Excluded(reason) => Span::styled(
            format!("not scored ({})", reason.name()),
            Style::new().fg(EXCLUDED),
        ),
        Verdict::Scored {
            pct_of_baseline,
            change_pct,
            on_target,
            ..
        } => Span::styled(
            format!(
                "{pct_of_baseline:.1} % of baseline  {change_pct:+.1} %  {}",
                if on_target { "ON TARGET" } else { "off target" }
            ),
            Style::new()
                .fg(if on_target { ON } else { OFF })
                .add_modifier(Modifier::BOLD),
        ),
    };
    Line::from(vec![Span::raw(head), tail])
}

/// The column of `pct_of_baseline` on a scale `width` cells wide.
fn column(pct_of_baseline: f64, width: u16) -> u16 {
    let (lo, hi) = SCALE_PCT;
    let share = ((pct_of_baseline - lo) / (hi - lo)).clamp(0.0, 1.0);
    let last = width.saturating_sub(1);
    (share * f64::from(last)).round() as u16
}

/// The share of baseline at column `x` of a scale `width` cells wide.
fn pct_at(x: u16, width: u16) -> f64 {
    let (lo, hi) = SCALE_PCT;
    lo + (hi - lo) * f64::from(x) / f64::from(width.saturating_sub(1).max(1))
}

/// The scale from 50 to 150 % of baseline: the target band in green, the current step's
/// marker above it in its verdict's colour.
fn draw_scale(view: &ConsoleView, frame: &mut Frame, marker: Rect, band: Rect, labels: Rect) {
    let width = band.width;
    let baseline_x = column(100.0, width);
    let cells: Vec<Span> = (0..width)
        .map(|x| {
            let pct = pct_at(x, width);
            let glyph = if x == baseline_x { "│" } else { "─" };
            if view.in_band(pct) {
                Span::styled(glyph, Style::new().fg(Color::Black).bg(ON))
            } else {
                Span::styled(glyph, Style::new().fg(Color::DarkGray))
            }
        })
        .collect();
    frame.render_widget(Paragraph::new(Line::from(cells)), band);

    if let Some(StepView {
        feedback:
            StepFeedback {
                verdict:
                    Verdict::Scored {
                        pct_of_baseline,
                        on_target,
                        ..
                    },
                ..
            },
        ..
    }) = view.current
        && view.connection != Connection::NoDaemon
    {
        let x = column(pct_of_baseline, width);
        let colour = if on_target { ON } else { OFF };
        let line = Line::from(vec![
            Span::raw(" ".repeat(usize::from(x))),
            Span::styled("▼", Style::new().fg(colour).add_modifier(Modifier::BOLD)),
        ]);
        frame.render_widget(Paragraph::new(line), marker);
    }

    let mut text = String::new();
    for pct in [50.0, 75.0, 100.0, 125.0, 150.0] {
        let label = format!("{pct:.0} %");
        let x = usize::from(column(pct, width));
        // Right-align the last label so it ends at the scale's end.
        let x = x.min(usize::from(width).saturating_sub(label.chars().count()));
        while text.chars().count() < x {
            text.push(' ');
        }
        text.push_str(&label);
    }
    frame.render_widget(
        Paragraph::new(Span::styled(text, Style::new().fg(Color::DarkGray))),
        labels,
    );
}

/// One strip cell: a scored step's % of baseline, or what else it was.
fn strip_cell(s: &StepView) -> Span<'static> {
    match s.feedback.verdict {
        Verdict::Scored {
            pct_of_baseline,
            on_target,
            ..
        } => Span::styled(
            format!("{pct_of_baseline:>5.0}"),
            Style::new().fg(if on_target { ON } else { OFF }),
        ),
        Verdict::Calibrating { .. } => Span::styled("  cal", Style::new().fg(CALIBRATING)),
        Verdict::Excluded(reason) => {
            let short = match reason {
                Exclusion::Interrupted => " intr",
                Exclusion::Short => " shrt",
                Exclusion::Stale => " stal",
                Exclusion::Fallback => " fbck",
            };
            Span::styled(short, Style::new().fg(EXCLUDED))
        }
    }
}

fn strip_lines(view: &ConsoleView) -> Vec<Line<'static>> {
    let mut lines = vec![Line::from(format!(
        "last {STRIP_STEPS} steps, % of baseline (cal baseline; intr shrt stal fbck not scored)"
    ))];
    for (leg, steps) in &view.strips {
        let mut spans = vec![Span::raw(format!("{:<6}", leg.name()))];
        spans.extend(steps.iter().map(strip_cell));
        lines.push(Line::from(spans));
    }
    lines
}

fn success_line(view: &ConsoleView) -> Line<'static> {
    let legs: Vec<String> = view
        .success
        .iter()
        .map(|(leg, on, of)| format!("{} {on}/{of}", leg.name()))
        .collect();
    Line::from(format!(
        "on target, last {SUCCESS_WINDOW} scored  {}",
        legs.join(" · ")
    ))
}

fn forces_line(view: &ConsoleView) -> Line<'static> {
    match view.current {
        Some(s) => Line::from(format!(
            "last step  medial {:.0} N · total {:.0} N · KAM {:.1} N·m",
            s.peak1_medial_n, s.peak1_total_n, s.peak_kam_nm
        )),
        None => Line::from("last step  —"),
    }
}

fn excluded_line(view: &ConsoleView) -> Line<'static> {
    let counts: Vec<String> = view
        .excluded
        .iter()
        .map(|(r, n)| format!("{} {n}", r.name()))
        .collect();
    Line::from(format!("excluded   {}", counts.join(" · ")))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use genu_schemas::{StepEvent, flags};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::buffer::Buffer;

    fn step(leg: u32, index: u64, peak1: f64, quality: u32) -> StepEvent {
        StepEvent {
            leg,
            step_index: index,
            peak1_medial_n: peak1,
            peak1_total_n: 2.0 * peak1,
            peak_kam_nm: peak1 / 40.0,
            quality,
            ..Default::default()
        }
    }

    /// A session with a right-leg baseline of 1000 N, a −10 % target, and `then` fed.
    fn session(then: &[StepEvent]) -> (FeedbackState, RecentSteps) {
        let mut state = FeedbackState::new(Metric::FirstPeak, 1, -10.0);
        let mut recent = RecentSteps::default();
        for s in std::iter::once(&step(0, 0, 1000.0, 0)).chain(then) {
            let f = state.on_step(s).unwrap();
            recent.push(StepView::new(f, s));
        }
        (state, recent)
    }

    fn render(view: &ConsoleView) -> Buffer {
        let mut terminal = Terminal::new(TestBackend::new(80, 24)).unwrap();
        terminal.draw(|f| draw(view, f)).unwrap();
        terminal.backend().buffer().clone()
    }

    fn row_text(buf: &Buffer, y: u16) -> String {
        (0..buf.area.width).map(|x| buf[(x, y)].symbol()).collect()
    }

    /// The first cell at which `text` starts, searching row by row.
    fn find(buf: &Buffer, text: &str) -> Option<(u16, u16)> {
        (0..buf.area.height).find_map(|y| {
            let row = row_text(buf, y);
            row.find(text)
                .map(|byte| (row[..byte].chars().count() as u16, y))
        })
    }

    fn view(state: &FeedbackState, recent: &RecentSteps, connection: Connection) -> ConsoleView {
        ConsoleView::new(state, recent, LegsShown::Both, connection, "genu", None)
    }

    #[test]
    fn a_first_peak_is_shown_while_the_foot_is_down() {
        // Baseline 1000 N (session's first steps), then a first peak of 850 N for step 2.
        let (state, recent) = session(&[step(0, 1, 900.0, 0)]);
        let e = genu_schemas::FirstPeakEvent {
            leg: 0,
            step_index: 2,
            peak1_medial_n: 850.0,
            ..Default::default()
        };
        let early = EarlyPeak::of(&state, &e).unwrap();
        assert!(early.on_target);
        let buf = render(&view(&state, &recent, Connection::Alive).with_early(Some(early)));
        let (x, y) = find(&buf, "right #2  first peak 850 N, foot down").unwrap();
        assert_eq!(buf[(x, y)].fg, Color::Green);
        assert!(row_text(&buf, y).contains("85.0 % of baseline"));
        // Only the right leg shown on the other leg's screen: not drawn.
        let left_only = ConsoleView::new(
            &state,
            &recent,
            LegsShown::Left,
            Connection::Alive,
            "genu",
            None,
        )
        .with_early(Some(early));
        assert!(find(&render(&left_only), "first peak 850").is_none());
    }

    #[test]
    fn an_on_target_step_and_the_target_band_are_green() {
        let (state, recent) = session(&[step(0, 1, 850.0, 0)]);
        let buf = render(&view(&state, &recent, Connection::Alive));
        let (x, y) = find(&buf, "ON TARGET").unwrap();
        assert_eq!(buf[(x, y)].fg, Color::Green);
        assert!(row_text(&buf, y).contains("85.0 % of baseline"));
        // The band covers ≤ 90 % of baseline: the scale's left end is green, its right end
        // (150 %) is not.
        let (mx, my) = find(&buf, "▼").unwrap();
        assert_eq!(buf[(mx, my)].fg, Color::Green);
        let band_y = my + 1;
        assert_eq!(buf[(1, band_y)].bg, Color::Green);
        assert_ne!(buf[(78, band_y)].bg, Color::Green);
        // 85 % sits inside the band, under the marker.
        assert_eq!(buf[(mx, band_y)].bg, Color::Green);
        // The strip shows the step's share in green too.
        let (sx, sy) = find(&buf, "   85").unwrap();
        assert_eq!(buf[(sx + 4, sy)].fg, Color::Green);
        // Nothing is cut off at 80×24: the ends of the longest lines are on screen.
        for end in ["legs both", "q quit", "KAM 21.2 N·m", "fallback 0"] {
            assert!(find(&buf, end).is_some(), "{end}");
        }
    }

    #[test]
    fn an_off_target_step_is_red_and_outside_the_band() {
        let (state, recent) = session(&[step(0, 1, 970.0, 0)]);
        let buf = render(&view(&state, &recent, Connection::Alive));
        let (x, y) = find(&buf, "off target").unwrap();
        assert_eq!(buf[(x, y)].fg, Color::Red);
        let (mx, my) = find(&buf, "▼").unwrap();
        assert_eq!(buf[(mx, my)].fg, Color::Red);
        assert_ne!(buf[(mx, my + 1)].bg, Color::Green);
    }

    #[test]
    fn excluded_counts_are_shown_by_reason() {
        let (state, recent) = session(&[
            step(1, 0, 900.0, flags::STEP_SHORT),
            step(1, 1, 900.0, flags::STEP_SHORT),
            step(0, 1, 900.0, flags::SOLVER_FALLBACK),
        ]);
        let buf = render(&view(&state, &recent, Connection::Alive));
        let (_, y) = find(&buf, "excluded ").unwrap();
        assert!(
            row_text(&buf, y).contains("interrupted 0 · short 2 · stale 0 · fallback 1"),
            "{}",
            row_text(&buf, y)
        );
        assert!(find(&buf, "not scored (fallback)").is_some());
    }

    #[test]
    fn no_daemon_is_said_and_hides_the_last_verdict() {
        let (state, recent) = session(&[step(0, 1, 850.0, 0)]);
        let buf = render(&view(&state, &recent, Connection::NoDaemon));
        let (x, y) = find(&buf, "no daemon").unwrap();
        assert_eq!(y, 0, "the title names the state");
        assert_eq!(buf[(x, y)].fg, Color::Red);
        assert!(find(&buf, "no daemon: no status from genud on prefix genu").is_some());
        assert!(find(&buf, "ON TARGET").is_none());
        assert!(find(&buf, "▼").is_none());
    }

    #[test]
    fn one_leg_at_a_time_shows_only_its_strip() {
        let (state, recent) = session(&[step(1, 0, 900.0, 0)]);
        let v = ConsoleView::new(
            &state,
            &recent,
            LegsShown::Right,
            Connection::Alive,
            "genu",
            None,
        );
        let buf = render(&v);
        assert!(find(&buf, "right #0").is_some());
        assert!(find(&buf, "left  ").is_none());
        assert_eq!(LegsShown::Right.next().next().next(), LegsShown::Right);
    }

    #[test]
    fn larger_screens_stretch_the_scale_and_small_ones_do_not_panic() {
        let (state, recent) = session(&[step(0, 1, 850.0, 0)]);
        let v = view(&state, &recent, Connection::Alive);
        for (w, h) in [(120, 40), (30, 8), (1, 1)] {
            let mut terminal = Terminal::new(TestBackend::new(w, h)).unwrap();
            terminal.draw(|f| draw(&v, f)).unwrap();
            let buf = terminal.backend().buffer();
            if w == 120 {
                // The 150 % label ends at the scale's right end, inside the border.
                let (x, _) = find(buf, "150 %").unwrap();
                assert_eq!(x + 5, w - 1);
            }
        }
    }

    #[test]
    fn keys_map_to_actions() {
        assert_eq!(Action::of_key('t', false), Some(Action::TargetDown));
        assert_eq!(Action::of_key('T', false), Some(Action::TargetUp));
        assert_eq!(Action::of_key('c', true), Some(Action::Quit));
        assert_eq!(Action::of_key('c', false), None);
        assert_eq!(Action::of_key('q', false), Some(Action::Quit));
    }
}
