//! One module per `genu` verb.

pub mod analyze;
pub mod bench;
pub mod bench_delay;
pub mod bench_ipc;
pub mod demo;
pub mod feedback;
pub mod live;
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
