//! Finding and loading the ONNX Runtime shared library (ort's `load-dynamic`): nothing is
//! downloaded at build time; `scripts/prepare-models.sh` puts the library in the model cache.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;

/// The library's file name inside `<models cache>/onnxruntime/`.
pub const ORT_LIBRARY_FILE: &str = "libonnxruntime.so.1.32.0";

/// The model cache: `AIRCAP_MODELS_DIR`, else `models/cache` under the workspace this crate was
/// built in, else `models/cache` relative to the working directory.
pub fn default_models_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("AIRCAP_MODELS_DIR") {
        return PathBuf::from(dir);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("models")
        .join("cache");
    if built.is_dir() {
        built
    } else {
        PathBuf::from("models/cache")
    }
}

/// `ORT_DYLIB_PATH` when set, else `<models_dir>/onnxruntime/libonnxruntime.so.1.32.0`.
pub fn ort_library_path(models_dir: &Path) -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) => PathBuf::from(p),
        None => models_dir.join("onnxruntime").join(ORT_LIBRARY_FILE),
    }
}

#[derive(Debug, Clone, thiserror::Error)]
#[error("cannot load ONNX Runtime from {path}: {reason} (run scripts/prepare-models.sh, or set ORT_DYLIB_PATH)")]
pub struct RuntimeError {
    pub path: PathBuf,
    pub reason: String,
}

static ENVIRONMENT: OnceLock<Result<Environment, RuntimeError>> = OnceLock::new();

/// The process-wide ONNX Runtime environment. The first call decides which library is loaded
/// (ONNX Runtime can be loaded once per process); later calls return the same result.
pub fn environment(library: &Path) -> Result<&'static Environment, RuntimeError> {
    let result = ENVIRONMENT.get_or_init(|| {
        let fail = |reason: String| RuntimeError {
            path: library.to_path_buf(),
            reason,
        };
        if !library.is_file() {
            return Err(fail("file not found".into()));
        }
        let builder = ort::init_from(library).map_err(|e| fail(e.to_string()))?;
        builder.with_name("aircap").build().map_err(|e| fail(e.to_string()))
    });
    result.as_ref().map_err(Clone::clone)
}

/// For tests and benchmarks that need prepared files: `Ok(Some(path))` when `path` exists,
/// `Ok(None)` when it is missing and `AIRCAP_ALLOW_MISSING_MODELS=1` (skip), else an error
/// saying how to prepare it — so that a CI without models fails instead of silently passing.
pub fn require_prepared(path: &Path) -> Result<Option<PathBuf>, String> {
    if path.exists() {
        return Ok(Some(path.to_path_buf()));
    }
    if std::env::var("AIRCAP_ALLOW_MISSING_MODELS").is_ok_and(|v| v == "1") {
        eprintln!(
            "skipping: {} is missing (AIRCAP_ALLOW_MISSING_MODELS=1)",
            path.display()
        );
        return Ok(None);
    }
    Err(format!(
        "{} is missing: run scripts/prepare-models.sh (or set ORT_DYLIB_PATH / AIRCAP_MODELS_DIR), or set AIRCAP_ALLOW_MISSING_MODELS=1 to skip",
        path.display()
    ))
}
