//! The command-line shells around the library.

pub mod filter;
pub mod plot;
pub mod push_sweep;
pub mod simulate;

use footfall::experiments::Scenario;
use footfall::settings::{Backend, WpgSettings};
use std::path::Path;

/// Loads and validates the WPG settings, with an error that names the file and the key.
pub fn load_settings(path: &Path, backend: Option<Backend>) -> Result<WpgSettings, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut s = WpgSettings::from_toml_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(b) = backend {
        s.solver.backend = b;
    }
    Ok(s)
}

pub fn load_scenario(path: &Path) -> Result<Scenario, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Scenario::from_toml_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}
