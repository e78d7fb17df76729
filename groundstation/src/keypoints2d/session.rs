//! ONNX Runtime session loading for the keypoint models (the process-wide environment and the
//! library lookup are the companion's: ONNX Runtime can be loaded once per process).

use std::path::Path;

use aircap_perception::runtime::environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::TensorRef;

use super::error::KeypointError;

/// A session on `model_path` with `intra_threads` threads, checked to have `input` and `outputs`.
pub fn open_session(
    ort_library: &Path,
    model_path: &Path,
    intra_threads: usize,
    input: &str,
    outputs: &[&str],
) -> Result<Session, KeypointError> {
    let env = environment(ort_library)?;
    let model_err = |reason: String| KeypointError::Model {
        path: model_path.to_path_buf(),
        reason,
    };
    if !model_path.is_file() {
        return Err(KeypointError::ModelsNotPrepared {
            path: model_path.to_path_buf(),
        });
    }
    let session = Session::builder(env)
        .and_then(|b| Ok(b.with_optimization_level(GraphOptimizationLevel::Level3)?))
        .and_then(|b| Ok(b.with_intra_threads(intra_threads.max(1))?))
        .and_then(|b| Ok(b.with_inter_threads(1)?))
        .and_then(|mut b| b.commit_from_file(model_path))
        .map_err(|e| model_err(e.to_string()))?;
    if !session.inputs().iter().any(|i| i.name() == input) {
        return Err(model_err(format!(
            "the model has no input {input:?} (description and model disagree)"
        )));
    }
    for name in outputs {
        if !session.outputs().iter().any(|o| o.name() == *name) {
            return Err(model_err(format!(
                "the model has no output {name:?} (description and model disagree)"
            )));
        }
    }
    Ok(session)
}

/// Run a one-input NHWC float model and copy out the named float outputs.
pub fn run_nhwc(
    session: &mut Session,
    model: &str,
    input_name: &str,
    input: &[f32],
    side_hw: [usize; 2],
    outputs: &[&str],
) -> Result<Vec<Vec<f32>>, KeypointError> {
    let infer_err = |reason: String| KeypointError::Inference {
        model: model.to_string(),
        reason,
    };
    let shape = [1usize, side_hw[0], side_hw[1], 3];
    let tensor = TensorRef::from_array_view((shape, input)).map_err(|e| infer_err(e.to_string()))?;
    let values = session
        .run(ort::inputs![input_name => tensor])
        .map_err(|e| infer_err(e.to_string()))?;
    outputs
        .iter()
        .map(|name| {
            let missing = || KeypointError::MissingOutput {
                model: model.to_string(),
                output: name.to_string(),
            };
            let v = values.get(name).ok_or_else(missing)?;
            let (_, data) = v.try_extract_tensor::<f32>().map_err(|_| missing())?;
            Ok(data.to_vec())
        })
        .collect()
}
