//! `genu status`: genud's latest `DaemonStatus`, for people or (`--json`) for scripts.

use std::time::Duration;

use anyhow::{Context, bail};

use genu_schemas::DaemonStatus;
use genu_schemas::ports::Session;

use crate::cli::StatusArgs;

pub fn run(args: StatusArgs) -> anyhow::Result<()> {
    let session = Session::open(&args.prefix, "genu-status")?;
    let status = fetch(&session, Duration::from_secs_f64(args.timeout.max(0.0)))?;
    let Some(s) = status else {
        bail!(
            "no status from genud on prefix {:?} within {} s: is it running with that prefix?",
            args.prefix,
            args.timeout
        );
    };
    if args.json {
        println!("{}", to_json(&s, &args.prefix));
    } else {
        print!("{}", to_text(&s, &args.prefix));
    }
    Ok(())
}

/// The newest status report within `timeout` (history gives the last one at once).
pub fn fetch(session: &Session, timeout: Duration) -> anyhow::Result<Option<DaemonStatus>> {
    let inbox = session
        .inbox::<DaemonStatus>(4, 1)
        .context("cannot subscribe to status")?;
    let mut latest = inbox.next_within(session, timeout)?;
    while let Some(s) = inbox.try_next()? {
        latest = Some(s);
    }
    Ok(latest)
}

pub fn wait_name(code: u32) -> &'static str {
    match code {
        0 => "event",
        1 => "spin",
        2 => "hybrid",
        _ => "unknown",
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1e3
}

pub fn to_json(s: &DaemonStatus, prefix: &str) -> serde_json::Value {
    let mut json = serde_json::json!({
        "prefix": prefix,
        "seq": s.seq,
        "uptime_ns": s.uptime_ns,
        "frames_in": s.frames_in,
        "frames_out": s.frames_out,
        "kinematics_in": s.kinematics_in,
        "steps_out": s.steps_out,
        "gaps": s.gaps,
        "rejected": s.rejected,
        "stale": s.stale,
        "fallbacks": s.fallbacks,
        "kinematics_rejected": s.kinematics_rejected,
        "kinematics_gaps": s.kinematics_gaps,
        "outliers": s.outliers,
        "discontinuities": s.discontinuities,
        "steps_interrupted": s.steps_interrupted,
        "kinematics_waits": s.kinematics_waits,
        "kinematics_wait_timeouts": s.kinematics_wait_timeouts,
        "publish_errors": s.publish_errors,
        "deadline_misses": s.deadline_misses,
        "latency_records_dropped": s.latency_records_dropped,
        "hot_loop_allocations": s.hot_loop_allocations,
        "ipc_allocations": s.ipc_allocations,
        "latency_p50_ns": s.latency_p50_ns,
        "latency_p99_ns": s.latency_p99_ns,
        "latency_p999_ns": s.latency_p999_ns,
        "latency_max_ns": s.latency_max_ns,
        "latency_total_p99_ns": s.latency_total_p99_ns,
        "latency_p50_us": us(s.latency_p50_ns),
        "latency_p99_us": us(s.latency_p99_ns),
        "latency_p999_us": us(s.latency_p999_ns),
        "latency_max_us": us(s.latency_max_ns),
        "knee_load_subscribers": s.knee_load_subscribers,
        "wait": wait_name(s.wait_strategy),
        "config_hash": format!("{:016x}", s.config_hash),
        "body_weight_n": s.body_weight_n,
        "height_m": s.height_m,
        "subject_session_id": format!("{:016x}", s.subject_session_id),
        "subject_name": subject_name(s),
        "subjects_rejected": s.subjects_rejected,
    });
    // Apart from the rest: one `json!` of every key passes serde_json's recursion limit.
    for (key, value) in [
        ("emg_in", s.emg_in),
        ("emg_rejected", s.emg_rejected),
        ("emg_gaps", s.emg_gaps),
    ] {
        json[key] = value.into();
    }
    json
}

/// The name of the subject in force; empty for genud's own config's.
pub fn subject_name(s: &DaemonStatus) -> &str {
    genu_schemas::subject::padded_str(&s.subject_name).unwrap_or("")
}

/// "subject S01 (session …), 61.4 kg, 1.78 m" or "subject of the config file, …".
fn subject_line(s: &DaemonStatus) -> String {
    let who = if s.subject_session_id == 0 {
        "subject of its config".to_string()
    } else {
        format!(
            "subject {:?} of session {:016x} (P/subject)",
            subject_name(s),
            s.subject_session_id
        )
    };
    format!(
        "{who}: {:.1} kg, {:.2} m; subjects refused {}",
        s.body_weight_n / genu_daemon::GRAVITY_M_S2,
        s.height_m,
        s.subjects_rejected
    )
}

fn to_text(s: &DaemonStatus, prefix: &str) -> String {
    format!(
        "genud on prefix {prefix}: up {:.1} s, wait {}, config {:016x}\n\
         frames in {} / out {}, kinematics {}, steps {}\n\
         gaps {}, rejected {}, stale {}, deadline misses {}, fallbacks {}, publish errors {}\n\
         kinematics rejected {}, kinematics gaps {}, outliers {}, discontinuities {}, interrupted steps {}\n\
         plate frames held for a late pose {} (of which the pose never came {})\n\
         EMG samples {}, EMG samples lost {}, P/emg frames refused {}\n\
         receive→publish latency (last second): p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs\n\
         allocations after warm-up: genu hot loop {}, inside iceoryx2 sends {}; knee_load subscribers {}\n\
         {}\n",
        s.uptime_ns as f64 * 1e-9,
        wait_name(s.wait_strategy),
        s.config_hash,
        s.frames_in,
        s.frames_out,
        s.kinematics_in,
        s.steps_out,
        s.gaps,
        s.rejected,
        s.stale,
        s.deadline_misses,
        s.fallbacks,
        s.publish_errors,
        s.kinematics_rejected,
        s.kinematics_gaps,
        s.outliers,
        s.discontinuities,
        s.steps_interrupted,
        s.kinematics_waits,
        s.kinematics_wait_timeouts,
        s.emg_in,
        s.emg_gaps,
        s.emg_rejected,
        us(s.latency_p50_ns),
        us(s.latency_p99_ns),
        us(s.latency_p999_ns),
        us(s.latency_max_ns),
        s.hot_loop_allocations,
        s.ipc_allocations,
        s.knee_load_subscribers,
        subject_line(s),
    )
}
