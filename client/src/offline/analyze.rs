//! A loaded recording analysed: the entry points `genu analyze`, `genu validate` and the
//! conditioning bench share. Without EMG the recording's samples go straight through
//! [`crate::offline::analysis::run`]; with the recording's EMG and `[emg]` channels, the
//! channels without a given maximum are calibrated on the trial first
//! ([`crate::offline::emg_gains`]).
//!
//! Owns the choice between the two and the EMG configuration it implies. Pure.

use genu_daemon::config::Config;
use genu_daemon::emg::EmgSample;
use genu_daemon::muscles::MuscleModel;
use genu_daemon::pipeline::PipelineError;

use crate::offline::analysis::{Analysis, run};
use crate::offline::emg_gains::{self, EmgGains};
use crate::offline::recording::Recording;
/// Runs the pipeline over a loaded recording with the embedded gait2392 model.
pub fn analyze(cfg: &Config, recording: &Recording) -> Result<Analysis, PipelineError> {
    analyze_with(cfg, MuscleModel::embedded()?, recording)
}

/// Runs the pipeline over a loaded recording with a given muscle model. With the
/// recording's EMG and `[emg]` channels, channels without a given maximum are calibrated on
/// the trial first ([`crate::offline::emg_gains`]); [`analyze_emg`] also returns the gains.
pub fn analyze_with(
    cfg: &Config,
    model: MuscleModel,
    recording: &Recording,
) -> Result<Analysis, PipelineError> {
    Ok(analyze_emg(cfg, model, recording)?.0)
}

/// [`analyze_with`], with the EMG gains it calibrated (`None` without EMG).
pub fn analyze_emg(
    cfg: &Config,
    model: MuscleModel,
    recording: &Recording,
) -> Result<(Analysis, Option<EmgGains>), PipelineError> {
    let samples = recording.samples();
    let Some((cfg, emg)) = emg_ready(cfg, &model, recording)? else {
        let analysis = run(cfg, model, &samples, recording.time_origin_s)?;
        return Ok((analysis, None));
    };
    let (analysis, gains, _) =
        emg_gains::calibrate_and_run(&cfg, &model, &samples, &emg, recording.time_origin_s)?;
    Ok((analysis, Some(gains)))
}

/// The recording's EMG samples and `cfg` set for them (the EMG's own rate), when the
/// recording has EMG and `[emg]` maps channels; `None` otherwise. A mapped name the model
/// does not know is an error.
pub fn emg_ready(
    cfg: &Config,
    model: &MuscleModel,
    recording: &Recording,
) -> Result<Option<(Config, Vec<EmgSample>)>, PipelineError> {
    let emg = recording.emg_samples();
    if emg.is_empty() || !cfg.emg.enabled() {
        return Ok(None);
    }
    let mut cfg = cfg.clone();
    if let Some(e) = &recording.emg {
        cfg.emg.rate_hz = e.rate_hz;
    }
    if let Some((label, name)) = cfg.emg.unknown_muscle(model) {
        return Err(PipelineError::Config(format!(
            "`[emg.muscles]` {label}: {name:?} is no muscle (without its _r/_l suffix) or \
             muscle group of the model"
        )));
    }
    Ok(Some((cfg, emg)))
}
