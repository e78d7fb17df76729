//! Detector model descriptions (`models/cache/detectors/*.toml`, shipped beside the models).

use std::path::Path;

use aircap_companion::perception::model_description::ModelDescription;

pub fn model_description(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(d) = ModelDescription::from_toml_str(text, Path::new("fuzz.toml")) {
        d.validate().expect("an accepted description validates");
        let _ = d.model_path(Path::new("models/cache/detectors/fuzz.toml"));
    }
}
