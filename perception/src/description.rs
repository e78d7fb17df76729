//! The one loader of model descriptions: the `<model>.toml` that `models/prepare/*.py` writes
//! next to each `.onnx` (format in docs/models.md). Detector ([`crate::model_description`])
//! and landmark ([`crate::landmark_description`]) descriptions share it: read, parse, validate,
//! with one error type naming the file and the field. Unknown keys are ignored so that the
//! preparation can add fields without breaking older readers.
//!
//! The only file access of the descriptions is here; parsing and validation are pure.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// Why a description could not be used.
#[derive(Debug, thiserror::Error)]
pub enum DescriptionError {
    #[error("cannot read {what} description {path}: {source} (run scripts/prepare-models.sh)")]
    Read {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{what} description {path} is not valid TOML for a {what}: {message}")]
    Parse {
        what: &'static str,
        path: PathBuf,
        message: String,
    },
    #[error("{what} description {name}: {field}: {reason}")]
    Invalid {
        what: &'static str,
        name: String,
        field: &'static str,
        reason: String,
    },
}

/// A model description that can be loaded with [`parse`] / [`load`].
pub trait Description: DeserializeOwned {
    /// What kind of model this describes, for messages ("detector", "landmark model").
    const WHAT: &'static str;

    /// The model's name (the `name` key).
    fn name(&self) -> &str;

    /// The `.onnx` file, relative to the description's directory (the `file` key).
    fn file(&self) -> &str;

    /// Checks the values beyond their types; errors come from [`Description::invalid`].
    fn validate(&self) -> Result<(), DescriptionError>;

    /// An [`DescriptionError::Invalid`] for this description.
    fn invalid(&self, field: &'static str, reason: impl Into<String>) -> DescriptionError {
        DescriptionError::Invalid {
            what: Self::WHAT,
            name: self.name().to_owned(),
            field,
            reason: reason.into(),
        }
    }
}

/// Parses and validates a description; `origin` names it in errors.
pub fn parse<D: Description>(text: &str, origin: &Path) -> Result<D, DescriptionError> {
    let d: D = toml::from_str(text).map_err(|e| DescriptionError::Parse {
        what: D::WHAT,
        path: origin.to_path_buf(),
        message: e.to_string(),
    })?;
    d.validate()?;
    Ok(d)
}

/// Reads, parses and validates the description at `path`.
pub fn load<D: Description>(path: &Path) -> Result<D, DescriptionError> {
    let text = std::fs::read_to_string(path).map_err(|source| DescriptionError::Read {
        what: D::WHAT,
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path)
}

/// The model file `file` next to a description at `description_path`.
pub fn model_path(description_path: &Path, file: &str) -> PathBuf {
    description_path.parent().unwrap_or(Path::new(".")).join(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    struct Toy {
        name: String,
        file: String,
        side: u32,
    }

    impl Description for Toy {
        const WHAT: &'static str = "toy";
        fn name(&self) -> &str {
            &self.name
        }
        fn file(&self) -> &str {
            &self.file
        }
        fn validate(&self) -> Result<(), DescriptionError> {
            if self.side == 0 {
                return Err(self.invalid("side", "zero"));
            }
            Ok(())
        }
    }

    #[test]
    fn errors_name_the_file_the_kind_and_the_field() {
        let ok: Toy = parse("name = 't'\nfile = 't.onnx'\nside = 3\nextra = 1", Path::new("t.toml")).unwrap();
        assert_eq!(ok.side, 3);
        let e = parse::<Toy>("name = 't'\nfile = 't.onnx'\nside = 0", Path::new("t.toml")).unwrap_err();
        assert_eq!(e.to_string(), "toy description t: side: zero");
        let e = parse::<Toy>("name = 't'", Path::new("dir/t.toml")).unwrap_err();
        assert!(
            matches!(e, DescriptionError::Parse { .. }) && e.to_string().contains("dir/t.toml"),
            "{e}"
        );
        let e = load::<Toy>(Path::new("/nonexistent/t.toml")).unwrap_err();
        assert!(
            matches!(e, DescriptionError::Read { .. }) && e.to_string().contains("prepare-models.sh"),
            "{e}"
        );
        assert_eq!(
            model_path(Path::new("/m/d/t.toml"), "t.onnx"),
            PathBuf::from("/m/d/t.onnx")
        );
    }
}
