//! One module per `genu` verb.

pub mod analyze;
pub mod bench;
pub mod bench_delay;
pub mod bench_ipc;
pub mod bench_load;
pub mod bench_procs;
pub mod bench_replay;
pub mod demo;
pub mod displays;
pub mod feedback;
pub mod lsl;
pub mod radiograph;
pub mod record;
pub mod replay;
pub mod report;
pub mod schema;
pub mod screen;
pub mod status;
pub mod track;
pub mod validate;

/// A `--config` file read and parsed (or the defaults), with the text and origin that
/// `Config::load_muscle_model` resolves the model against.
pub struct LoadedConfig {
    pub config: genu_daemon::config::Config,
    pub text: String,
    pub origin: String,
}

impl LoadedConfig {
    pub fn from_arg(path: Option<&std::path::Path>) -> anyhow::Result<LoadedConfig> {
        use anyhow::Context;
        let Some(path) = path else {
            return Ok(LoadedConfig {
                config: genu_daemon::config::Config::default(),
                text: String::new(),
                origin: "<defaults>".to_string(),
            });
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let origin = path.display().to_string();
        Ok(LoadedConfig {
            config: genu_daemon::config::Config::from_toml(&text, &origin)?,
            text,
            origin,
        })
    }

    /// The configured muscle model, relative to the config file, as genud would load it.
    pub fn muscle_model(
        &self,
        path: Option<&std::path::Path>,
    ) -> anyhow::Result<genu_daemon::muscles::MuscleModel> {
        Ok(self.config.load_muscle_model(
            &self.text,
            &self.origin,
            path.and_then(|p| p.parent()),
        )?)
    }
}

/// A trial loaded for an offline verb: the `--config` (or defaults) with the manifest's
/// subject applied, its muscle model, and the recording, whose reader notes are printed
/// after `verb: `.
pub struct OfflineTrial {
    pub config: genu_daemon::config::Config,
    pub model: genu_daemon::muscles::MuscleModel,
    pub recording: genu_client::offline::recording::Recording,
}

impl OfflineTrial {
    pub fn load(
        verb: &str,
        config: Option<&std::path::Path>,
        trial: &std::path::Path,
        data_dir: Option<&std::path::Path>,
    ) -> anyhow::Result<OfflineTrial> {
        let loaded = LoadedConfig::from_arg(config)?;
        let model = loaded.muscle_model(config)?;
        let mut cfg = loaded.config;
        // The legs analysed reach the calibration: one that is not may be left uncalibrated.
        let legs: Vec<genu_schemas::Leg> = cfg.legs().collect();
        let recording =
            genu_client::offline::recording::Recording::load_for(trial, data_dir, &legs)?;
        recording.manifest.apply_to(&mut cfg);
        check_manifest_names(&cfg, &model, trial)?;
        for note in &recording.notes {
            eprintln!("{verb}: {note}");
        }
        Ok(OfflineTrial {
            config: cfg,
            model,
            recording,
        })
    }

    /// The analysis, with the EMG gains printed when it calibrated any.
    pub fn analyze(&self, verb: &str) -> anyhow::Result<genu_client::offline::analysis::Analysis> {
        let (analysis, gains) = genu_client::offline::analyze::analyze_emg(
            &self.config,
            self.model.clone(),
            &self.recording,
        )?;
        if let Some(g) = &gains {
            analyze::print_emg_gains(verb, g);
        }
        Ok(analysis)
    }
}

/// Checks the trial manifest's `[weights]` (and `[emg]` muscles), applied over the config,
/// against the muscle model loaded from the config: a misspelt name would weigh nothing.
pub fn check_manifest_names(
    cfg: &genu_daemon::config::Config,
    model: &genu_daemon::muscles::MuscleModel,
    manifest: &std::path::Path,
) -> anyhow::Result<()> {
    // The text only finds the key's line; a manifest just loaded is readable.
    let text = std::fs::read_to_string(manifest).unwrap_or_default();
    Ok(cfg.check_names(model, &text, &manifest.display().to_string())?)
}
