//! The command-line shells around the library.

pub mod filter;
pub mod plot;
pub mod push_sweep;
pub mod simulate;

use footfall::experiments::Scenario;
use footfall::settings::{Backend, WpgSettings};
use std::path::{Path, PathBuf};

/// The shipped settings (`config/hrp2.toml`), built into the binary: what every command uses
/// unless `--config FILE` or the environment variable `FOOTFALL_CONFIG` names a file, so that
/// the binary works from any directory.
pub const SHIPPED_SETTINGS: &str = include_str!("../../../config/hrp2.toml");

/// Loads and validates the settings of `--config` if given, else of `$FOOTFALL_CONFIG` if set,
/// else the shipped ones (errors name the file and the key); and where they came from, for the log.
pub fn load_settings(path: Option<&Path>, backend: Option<Backend>) -> Result<(WpgSettings, String), String> {
    let env = std::env::var_os("FOOTFALL_CONFIG").filter(|v| !v.is_empty()).map(PathBuf::from);
    let (text, source) = match path.map(Path::to_path_buf).or(env) {
        Some(p) => {
            let text = std::fs::read_to_string(&p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            (text, p.display().to_string())
        }
        None => (SHIPPED_SETTINGS.to_string(), "the shipped config/hrp2.toml (built in)".to_string()),
    };
    let mut s = WpgSettings::from_toml_str(&text).map_err(|e| format!("{source}: {e}"))?;
    if let Some(b) = backend {
        s.solver.backend = b;
    }
    Ok((s, source))
}

pub fn load_scenario(path: &Path) -> Result<Scenario, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Scenario::from_toml_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}
