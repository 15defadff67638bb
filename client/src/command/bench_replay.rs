//! `genu bench qp --replay FILE`: one solve genud dumped under `--dump-failing`, solved again
//! by the same fallback chain (`static_opt::fallback_chain`), with each solver's status and
//! time.
//!
//! The chain starts from a fresh active-set solver, so its warm step starts cold (and a problem
//! it solves is reported `Warm`): the working set genud's warm start began from is not in the
//! file. Without a clock the solvers are never
//! stopped, so a solve that fell back only because the frame ran out of budget solves here; one
//! that failed on its data fails again.

use std::path::Path;
use std::time::Instant;

use anyhow::Context;

use genu_daemon::qp::clarabel::ClarabelQp;
use genu_daemon::qp::{ActiveSetSolver, QpProblem, Start};
use genu_daemon::static_opt::{FailingFrame, SolvePath, fallback_chain};

/// Timed repetitions of each solver; the median is reported.
const REPEATS: usize = 25;

/// The median of `REPEATS` runs of `solve`, µs, and its last result.
fn timed<R>(mut solve: impl FnMut() -> R) -> (f64, R) {
    let mut ns = Vec::with_capacity(REPEATS);
    let mut last = None;
    for _ in 0..REPEATS {
        let start = Instant::now();
        last = Some(solve());
        ns.push(start.elapsed().as_nanos() as u64);
    }
    ns.sort_unstable();
    let median_us = ns[REPEATS / 2] as f64 / 1e3;
    // REPEATS > 0: `last` is set.
    (median_us, last.unwrap_or_else(solve))
}

/// The chain's path on `problem` from a fresh active-set solver, with nothing to hold.
fn chain(problem: &QpProblem, clarabel: Option<&mut ClarabelQp>) -> SolvePath {
    let mut solver = ActiveSetSolver::new();
    fallback_chain(problem, &mut solver, clarabel, false, &mut || false).0
}

/// Replays `file` and prints the result, as JSON with `json`.
pub fn run(file: &Path, json: bool) -> anyhow::Result<()> {
    let text =
        std::fs::read_to_string(file).with_context(|| format!("cannot read {}", file.display()))?;
    let frame = FailingFrame::from_json(&text).with_context(|| file.display().to_string())?;
    let problem = &frame.problem;
    // Built once, as genud builds its Clarabel fallback once per leg.
    let mut fallback = ClarabelQp::new(problem).ok();
    let (chain_us, path) = timed(|| chain(problem, fallback.as_mut()));
    let mut cold = ActiveSetSolver::new();
    let (cold_us, cold_status) = timed(|| cold.solve(problem, Start::Cold, &mut || false));
    let cold_iterations = cold.iterations();
    let clarabel = ClarabelQp::new(problem).ok().map(|mut c| {
        let (us, status) = timed(|| c.solve(problem, &mut || false));
        (us, status, c.iterations())
    });
    let clarabel_status = match &clarabel {
        Some((_, Ok(status), _)) => format!("{status:?}"),
        Some((_, Err(e), _)) => format!("error: {e}"),
        None => "not built for this problem".to_string(),
    };
    let report = serde_json::json!({
        "file": file.display().to_string(),
        "seq": frame.seq,
        "leg": format!("{:?}", frame.leg).to_lowercase(),
        "n": problem.n(),
        "dumped_path": frame.path.name(),
        "replayed_path": path.name(),
        "chain_median_us": chain_us,
        "cold_status": format!("{cold_status:?}"),
        "cold_iterations": cold_iterations,
        "cold_median_us": cold_us,
        "clarabel_status": clarabel_status,
        "clarabel_iterations": clarabel.as_ref().map_or(0, |c| c.2),
        "clarabel_median_us": clarabel.as_ref().map_or(0.0, |c| c.0),
        "validation": problem.validate().err().map(|e| e.to_string()),
    });
    if json {
        println!("{report}");
        return Ok(());
    }
    println!(
        "replay of {} (seq {}, {:?} leg, {} variables): dumped {:?}, replayed {path:?}",
        file.display(),
        frame.seq,
        frame.leg,
        problem.n(),
        frame.path
    );
    println!("  fallback chain        median {chain_us:8.2} µs");
    println!(
        "  cold active set       median {cold_us:8.2} µs  {cold_status:?} after {cold_iterations} iterations"
    );
    match &clarabel {
        Some((us, _, iterations)) => println!(
            "  Clarabel              median {us:8.2} µs  {clarabel_status} after {iterations} iterations"
        ),
        None => println!("  Clarabel              {clarabel_status}"),
    }
    if let Err(e) = problem.validate() {
        println!("  problem data: {e}");
    }
    Ok(())
}
