//! The per-MAV daemon configuration: one TOML file per MAV.
//!
//! Parsing is strict (`deny_unknown_fields`: a misspelt key is an error, not a silent
//! default) and [`CompanionConfig::validate`] checks every value, naming the field.

mod schema;
mod validate;

pub use schema::*;
pub use validate::ConfigError;

use std::path::Path;

impl CompanionConfig {
    /// Parse and validate a TOML document.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: CompanionConfig = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Read, parse and validate a file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }
}
