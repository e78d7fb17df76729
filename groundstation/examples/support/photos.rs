//! The real photographs of `models/photos.toml` with their hand-checked person boxes (included
//! with `#[path]` by the keypoint tests and examples).

#![allow(dead_code)]

use std::path::Path;

use aircap_protocol::PixelRect;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
struct PhotoList {
    photo: Vec<PhotoEntry>,
}

#[derive(Debug, Deserialize)]
struct PhotoEntry {
    name: String,
    file: String,
    width: u32,
    height: u32,
    #[serde(default)]
    person: Vec<PersonEntry>,
}

#[derive(Debug, Deserialize)]
struct PersonEntry {
    #[serde(rename = "box")]
    box_px: [f64; 4],
}

/// A loaded photograph.
pub struct Photo {
    pub name: String,
    pub width_px: u32,
    pub height_px: u32,
    pub rgb: Vec<u8>,
    /// Reference person boxes in the protocol's continuous pixel convention.
    pub people: Vec<PixelRect>,
}

/// `models/photos.toml` (committed) and the photos it names under `models_dir`.
pub fn load_photos(photos_toml: &Path, models_dir: &Path) -> Result<Vec<Photo>, String> {
    let text = std::fs::read_to_string(photos_toml).map_err(|e| format!("{}: {e}", photos_toml.display()))?;
    let list: PhotoList = toml::from_str(&text).map_err(|e| format!("{}: {e}", photos_toml.display()))?;
    list.photo
        .into_iter()
        .map(|p| {
            let path = models_dir.join(&p.file);
            let img = image::open(&path)
                .map_err(|e| format!("{}: {e} (run scripts/prepare-models.sh)", path.display()))?
                .to_rgb8();
            if img.width() != p.width || img.height() != p.height {
                return Err(format!(
                    "{}: {}×{}, photos.toml says {}×{}",
                    path.display(),
                    img.width(),
                    img.height(),
                    p.width,
                    p.height
                ));
            }
            // photos.toml boxes cover whole pixels [x0, x1) with the origin at the top-left
            // corner; the protocol puts pixel centres on integers.
            let people = p
                .person
                .iter()
                .map(|b| PixelRect {
                    x_min_px: b.box_px[0] - 0.5,
                    y_min_px: b.box_px[1] - 0.5,
                    x_max_px: b.box_px[2] - 0.5,
                    y_max_px: b.box_px[3] - 0.5,
                })
                .collect();
            Ok(Photo {
                name: p.name,
                width_px: img.width(),
                height_px: img.height(),
                rgb: img.into_raw(),
                people,
            })
        })
        .collect()
}

pub fn photos_toml() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("models")
        .join("photos.toml")
}
