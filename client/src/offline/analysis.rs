//! Offline analysis: the same pipeline genud runs live, over a loaded recording, with results
//! on the recording's own time axis (docs/cli.md), so they line up with OpenSim's.
//!
//! Owns running the pipeline over a sample list and writing `frames.csv`, `steps.csv` and
//! `frames.sto`. Pure apart from the writers it is handed.

use std::io::{self, Write};

use genu_daemon::config::Config;
use genu_daemon::emg::EmgSample;

use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::{Pipeline, PipelineError};
use genu_schemas::{KneeLoadFrame, Leg, StepEvent};

use crate::formats::csv;
use crate::formats::stream::{Input, TrialSample, in_order};
use crate::formats::trial::Table;

/// Everything one analysis produced.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// One knee-load frame per plate frame, in order.
    pub frames: Vec<KneeLoadFrame>,
    /// Steps in the order they completed.
    pub steps: Vec<StepEvent>,
    /// Legs the configuration computes.
    pub legs: Vec<Leg>,
    /// Recording time (s) of `t_ns = 0`.
    pub time_origin_s: f64,
}

/// Runs the pipeline over `samples` with the given muscle model.
pub fn run(
    cfg: &Config,
    model: MuscleModel,
    samples: &[TrialSample],
    time_origin_s: f64,
) -> Result<Analysis, PipelineError> {
    run_with_emg(cfg, model, samples, &[], time_origin_s)
}

/// [`run`] with EMG samples (time-ordered), each given to the pipeline before the plate
/// frame of the same instant.
pub fn run_with_emg(
    cfg: &Config,
    model: MuscleModel,
    samples: &[TrialSample],
    emg: &[EmgSample],
    time_origin_s: f64,
) -> Result<Analysis, PipelineError> {
    run_observed(cfg, model, samples, emg, time_origin_s, &mut |_, _| {})
}

/// [`run_with_emg`], showing `observe` the pipeline after every plate frame with the frame
/// it produced.
pub(crate) fn run_observed(
    cfg: &Config,
    model: MuscleModel,
    samples: &[TrialSample],
    emg: &[EmgSample],
    time_origin_s: f64,
    observe: &mut dyn FnMut(&Pipeline, &KneeLoadFrame),
) -> Result<Analysis, PipelineError> {
    let mut pipeline = Pipeline::with_model(cfg, model)?;
    let mut frames = Vec::new();
    let mut steps = Vec::new();
    for input in in_order(samples, emg) {
        match input {
            Input::Emg(e) => pipeline.push_emg(e),
            Input::Trial(TrialSample::Plates(f)) => {
                let out = pipeline.process_plates(f);
                observe(&pipeline, &out.frame);
                frames.push(out.frame);
                steps.extend(out.steps.iter().flatten().copied());
            }
            Input::Trial(TrialSample::Kinematics(f)) => pipeline.push_kinematics(f),
        }
    }
    Ok(Analysis {
        frames,
        steps,
        legs: cfg.legs().collect(),
        time_origin_s,
    })
}

impl Analysis {
    /// Why `leg` has no step, in words a user can act on; for a leg with steps, an empty
    /// string. A step needs a heel strike genu saw (the leg unloaded, then loaded) and the
    /// toe-off that ends it (docs/signals.md).
    pub fn no_step_reason(&self, leg: Leg) -> String {
        if self.steps.iter().any(|s| s.leg as usize == leg.index()) {
            return String::new();
        }
        let stance: Vec<(f64, bool)> = self
            .frames
            .iter()
            .map(|f| (self.time_s(f.t_source_ns), f.legs[leg.index()].stance != 0))
            .collect();
        let Some(&(first_s, loaded_at_start)) = stance.first() else {
            return "the recording has no plate frames".to_string();
        };
        let last_s = stance.last().map_or(first_s, |s| s.0);
        let heel_strike = stance
            .windows(2)
            .find(|w| !w[0].1 && w[1].1)
            .map(|w| w[1].0);
        match (heel_strike, loaded_at_start) {
            (None, false) => "no plate ever loaded it; check the manifest's `[plates] mapping` \
                              (with \"auto\", a plate goes to the foot nearest it)"
                .to_string(),
            (None, true) => format!(
                "it is already loaded in the first plate frame ({first_s:.3} s), so genu never \
                 saw its heel strike and counts no stance; the recording (or a cropped TRC/MOT) \
                 must begin before foot strike"
            ),
            (Some(t), _) => format!(
                "its stance from {t:.3} s has no toe-off before the recording ends at \
                 {last_s:.3} s, or was cut by a gap in the data (see the frames' quality)"
            ),
        }
    }

    /// Recording time, s, of a stream time stamp.
    pub fn time_s(&self, t_ns: u64) -> f64 {
        self.time_origin_s + t_ns as f64 * 1e-9
    }

    /// `frames.csv`.
    pub fn write_frames_csv(
        &self,
        out: &mut impl Write,
        header: &[(&str, String)],
    ) -> io::Result<()> {
        csv::write_header(out, header)?;
        writeln!(out, "{}", csv::FRAME_COLUMNS)?;
        for f in &self.frames {
            csv::write_frame(out, f, self.time_s(f.t_source_ns), &self.legs)?;
        }
        Ok(())
    }

    /// `steps.csv`.
    pub fn write_steps_csv(
        &self,
        out: &mut impl Write,
        header: &[(&str, String)],
    ) -> io::Result<()> {
        csv::write_header(out, header)?;
        writeln!(out, "{}", csv::STEP_COLUMNS)?;
        for s in &self.steps {
            csv::write_step(out, s, |ns| self.time_s(ns))?;
        }
        Ok(())
    }

    /// The per-frame results as an OpenSim table: `time`, then per computed leg (`_r`/`_l`)
    /// medial, lateral and total force (N), KAM and KFM (N·m), knee flexion (degrees), stance
    /// and quality. `inDegrees=yes` because flexion is in degrees.
    pub fn sto_table(&self) -> Table {
        let mut labels = vec!["time".to_string()];
        let fields = [
            "medial_force",
            "lateral_force",
            "total_force",
            "kam",
            "kfm",
            "knee_flexion",
            "stance",
            "quality",
        ];
        for leg in &self.legs {
            let sfx = match leg {
                Leg::Right => "r",
                Leg::Left => "l",
            };
            labels.extend(fields.iter().map(|f| format!("{f}_{sfx}")));
        }
        let rows = self
            .frames
            .iter()
            .map(|f| {
                let mut row = vec![self.time_s(f.t_source_ns)];
                for leg in &self.legs {
                    let l = &f.legs[leg.index()];
                    row.extend([
                        l.medial_n,
                        l.lateral_n,
                        l.total_n,
                        l.kam_nm,
                        l.kfm_nm,
                        l.flexion_rad.to_degrees(),
                        f64::from(l.stance),
                        f64::from(l.quality),
                    ]);
                }
                row
            })
            .collect();
        Table {
            name: "genu knee loads".to_string(),
            header: vec![(
                String::new(),
                "Forces in N, moments in N·m (external KAM/KFM, docs/conventions.md), knee flexion in degrees".to_string(),
            )],
            in_degrees: true,
            labels,
            rows,
        }
    }
}
