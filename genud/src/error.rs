//! The shell's error: what can stop genud between reading its configuration and the end of
//! its threads. The pipeline's own errors are wrapped, never restated.

use genu_daemon::config::ConfigError;
use genu_daemon::pipeline::PipelineError;
use genu_schemas::ports::IpcError;

/// Errors of the daemon shell.
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    /// The configuration was rejected.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A service or port could not be opened.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The pipeline could not be built.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A thread could not be started or died.
    #[error("{0}")]
    Thread(String),
}
