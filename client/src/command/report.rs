//! `genu report`: reads a session's steps.csv (and frames.csv), scores it as `genu feedback`
//! did, writes the PNG and prints the summary.

use anyhow::Context;

use genu_client::feedback::scoring::SubjectFile;
use genu_client::offline::report::{self, ReportSettings};

use crate::cli::ReportArgs;
use crate::command::displays::metric;

pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let steps = report::read_steps(&args.steps)?;
    let baseline = match &args.subject {
        Some(path) => Some(SubjectFile::load(path)?.baseline),
        None => None,
    };
    let settings = ReportSettings {
        metric: metric(args.scoring.metric),
        baseline_steps: args.scoring.baseline_steps,
        target_change_pct: args.scoring.target,
        baseline,
    };
    let summary = report::summarise(&steps, &settings);
    let curves = match &args.frames {
        Some(path) => Some(report::stance_curves(&summary, &report::read_frames(path)?)),
        None => None,
    };
    let png = report::render_png(&summary, curves.as_ref(), args.size)?;
    std::fs::write(&args.out, png).with_context(|| format!("writing {}", args.out.display()))?;
    for line in report::summary_lines(&summary) {
        println!("{line}");
    }
    println!("report: {}", args.out.display());
    Ok(())
}
