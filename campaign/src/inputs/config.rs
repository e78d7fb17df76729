//! The per-MAV TOML config (an operator-edited file).

use aircap_companion::config::CompanionConfig;

/// Parse + validate; an accepted config validates again (the parser's own check held).
pub fn companion_config(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(cfg) = CompanionConfig::from_toml_str(text) {
        cfg.validate().expect("an accepted config validates");
    }
}
