//! `controller push-sweep`: the push-recovery table of the paper's Sec. V-B.

use std::path::PathBuf;

/// Arguments of `controller push-sweep`.
#[derive(clap::Args, Debug)]
pub struct PushSweepArgs {
    /// Walking pattern generator settings.
    #[arg(long, default_value = "config/hrp2.toml")]
    pub config: PathBuf,
    /// Output directory.
    #[arg(long, default_value = "out/push_sweep")]
    pub out: PathBuf,
}

pub fn push_sweep(_args: &PushSweepArgs) -> Result<(), String> {
    Err("push-sweep is not built yet".into())
}
