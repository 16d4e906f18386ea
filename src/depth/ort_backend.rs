//! The depth model on ONNX Runtime, through `ort`.

use std::path::{Path, PathBuf};

use ndarray::{Array4, ArrayView4, Axis, Ix4, Slice};
use ort::environment::Environment;
use ort::ep::ExecutionProvider as _;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};

use super::{
    runtime, DepthBackend, DepthError, ModelInfo, ModelInput, Provider, DEFAULT_INPUT_SIZE,
    DEPTH_OUTPUT, PRIOR_INPUT, RGB_INPUT,
};

/// Metadata keys the export script writes into the ONNX file.
pub const META_NAME: &str = "quaygrasp.name";
/// See [`META_NAME`].
pub const META_VERSION: &str = "quaygrasp.version";
/// See [`META_NAME`]; the value is "WxH", e.g. "320x240".
pub const META_INPUT_SIZE: &str = "quaygrasp.input_size";
/// Metadata key saying which prior the model was trained with.
pub const META_PRIOR: &str = "quaygrasp.prior";

/// Environment variable that sets ONNX Runtime's intra-op spin-waiting: "1" spins
/// (ONNX Runtime's own default), "0" parks idle pool threads at once. Unset uses
/// [`DEFAULT_INTRA_OP_SPINNING`]. Spinning threads burn the cores that decoding and
/// planning need between executions; see loadtest/README.md for the measurements.
pub const SPINNING_ENV: &str = "QUAYGRASP_ORT_SPINNING";

/// Spin-waiting when [`SPINNING_ENV`] is unset: off, because the model shares its
/// cores with decoding and planning (on 2 cores the service gained about 7% with it
/// off; loadtest/README.md). None would leave ONNX Runtime's default (on).
pub const DEFAULT_INTRA_OP_SPINNING: Option<bool> = Some(false);

/// The spin setting [`SPINNING_ENV`] asks for, else the default.
pub fn intra_op_spinning() -> Option<bool> {
    match std::env::var(SPINNING_ENV).ok().as_deref().map(str::trim) {
        Some("1") | Some("true") | Some("on") => Some(true),
        Some("0") | Some("false") | Some("off") => Some(false),
        _ => DEFAULT_INTRA_OP_SPINNING,
    }
}

/// How to load and run the model.
#[derive(Debug, Clone, PartialEq)]
pub struct OrtConfig {
    /// The .onnx file.
    pub model_path: PathBuf,
    /// Intra-op threads; None lets ONNX Runtime choose (one per physical core).
    pub intra_threads: Option<usize>,
    /// The execution provider to ask for; CUDA falls back to CPU when unavailable.
    pub provider: Provider,
    /// The ONNX Runtime library; None uses ORT_DYLIB_PATH or the search in [`runtime`].
    pub runtime_path: Option<PathBuf>,
}

impl OrtConfig {
    /// CPU, ONNX Runtime's thread default, library found by [`runtime::locate`].
    pub fn new(model_path: impl Into<PathBuf>) -> Self {
        Self {
            model_path: model_path.into(),
            intra_threads: None,
            provider: Provider::Cpu,
            runtime_path: None,
        }
    }
}

/// An ONNX Runtime session holding the depth model.
pub struct OrtBackend {
    /// The session; `run` needs `&mut`, so one backend serves one worker.
    session: Session,
    /// What was loaded and where it runs.
    info: ModelInfo,
}

impl std::fmt::Debug for OrtBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OrtBackend")
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

/// Builds a session on `provider`. It returns `ort::Result` because builder errors
/// carry the builder and are not `Send`; the caller turns them into [`DepthError`]
/// straight away.
fn build_session(
    env: &Environment,
    config: &OrtConfig,
    provider: Provider,
) -> ort::Result<Session> {
    let mut builder = Session::builder(env)?;
    if let Some(n) = config.intra_threads {
        builder = builder.with_intra_threads(n)?;
    }
    if let Some(spin) = intra_op_spinning() {
        builder = builder.with_intra_op_spinning(spin)?;
    }
    if provider == Provider::Cuda {
        if !ort::ep::CUDA::is_available()? {
            return Err(ort::Error::new(
                "this ONNX Runtime build has no CUDA execution provider (scripts/fetch-onnxruntime.sh --gpu fetches one)",
            ));
        }
        // error_on_failure: a silent CPU fallback inside ort would leave us reporting CUDA.
        builder = builder
            .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])?;
    }
    builder.commit_from_file(&config.model_path)
}

impl OrtBackend {
    /// Loads the ONNX Runtime library (once per process) and the model, and checks the
    /// model's inputs and outputs against the convention in [`super`].
    pub fn new(config: &OrtConfig) -> Result<Self, DepthError> {
        if !config.model_path.is_file() {
            return Err(DepthError::ModelNotFound(config.model_path.clone()));
        }
        let (env, runtime_path) =
            runtime::environment(config.runtime_path.as_deref(), config.provider)?;
        let load_error = |e: ort::Error| DepthError::ModelLoad {
            path: config.model_path.clone(),
            message: e.message().replace('\n', " "),
        };
        let (session, provider, note) = match build_session(&env, config, config.provider) {
            Ok(session) => (session, config.provider, None),
            Err(e) if config.provider == Provider::Cuda => {
                // Any CUDA failure (no CUDA build, missing CUDA/cuDNN libraries, no
                // device) falls back to CPU, and the reason is kept for the logs.
                let reason = format!(
                    "CUDA unavailable, using CPU: {}",
                    e.message().replace('\n', " ")
                );
                let session = build_session(&env, config, Provider::Cpu).map_err(load_error)?;
                (session, Provider::Cpu, Some(reason))
            }
            Err(e) => return Err(load_error(e)),
        };
        let info = inspect(
            &session,
            &config.model_path,
            runtime_path,
            config.provider,
            provider,
            note,
        )?;
        Ok(Self { session, info })
    }

    /// Runs one chunk whose batch size the graph accepts.
    fn run_views(
        &mut self,
        rgb: ArrayView4<'_, f32>,
        prior: ArrayView4<'_, f32>,
    ) -> Result<Array4<f32>, DepthError> {
        let n = rgb.dim().0;
        // Zero-copy: ort reads the batch's own buffers (both are in standard layout).
        let rgb = TensorRef::from_array_view(rgb).map_err(DepthError::ort("rgb tensor"))?;
        let prior =
            TensorRef::from_array_view(prior).map_err(DepthError::ort("plane_prior tensor"))?;
        let outputs = self
            .session
            .run(ort::inputs![RGB_INPUT => rgb, PRIOR_INPUT => prior])
            .map_err(DepthError::ort("running the depth model"))?;
        let value = outputs.get(DEPTH_OUTPUT).ok_or_else(|| DepthError::Ort {
            context: "running the depth model",
            message: format!("no output named {DEPTH_OUTPUT}"),
        })?;
        let view = value
            .try_extract_array::<f32>()
            .map_err(DepthError::ort("reading depth_norm"))?;
        let got = view.shape().to_vec();
        let (w, h) = self.info.input_size;
        let expected = vec![n, 1, h as usize, w as usize];
        if got != expected {
            return Err(DepthError::OutputShape { got, expected });
        }
        let view = view
            .into_dimensionality::<Ix4>()
            .map_err(|_| DepthError::OutputShape { got, expected })?;
        Ok(view.to_owned())
    }
}

impl DepthBackend for OrtBackend {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn run(&mut self, batch: &ModelInput) -> Result<Array4<f32>, DepthError> {
        if batch.size() != self.info.input_size {
            return Err(DepthError::InvalidBatch(format!(
                "batch is {}x{}, the model takes {}x{}",
                batch.size().0,
                batch.size().1,
                self.info.input_size.0,
                self.info.input_size.1
            )));
        }
        match self.info.fixed_batch {
            Some(b) if b != batch.len() => {
                if batch.len() % b != 0 {
                    return Err(DepthError::InvalidBatch(format!(
                        "the model's batch size is fixed at {b}, the batch has {} frames",
                        batch.len()
                    )));
                }
                // A fixed-batch export still serves any multiple: run it in chunks.
                // Chunks along the outer axis of a standard-layout array stay contiguous.
                let mut parts = Vec::with_capacity(batch.len() / b);
                for start in (0..batch.len()).step_by(b) {
                    // Not `s![]`: the macro expands to an `allow(unsafe_code)` the crate forbids.
                    let range = Slice::from(start..start + b);
                    parts.push(self.run_views(
                        batch.rgb.slice_axis(Axis(0), range),
                        batch.plane_prior.slice_axis(Axis(0), range),
                    )?);
                }
                let views: Vec<_> = parts.iter().map(|p| p.view()).collect();
                ndarray::concatenate(Axis(0), &views)
                    .map_err(|e| DepthError::InvalidBatch(e.to_string()))
            }
            _ => self.run_views(batch.rgb.view(), batch.plane_prior.view()),
        }
    }
}

/// Static shape of a float tensor outlet, or why it is not one.
fn tensor_shape(session: &Session, name: &str, inputs: bool) -> Result<Vec<i64>, String> {
    let outlets = if inputs {
        session.inputs()
    } else {
        session.outputs()
    };
    let outlet = outlets.iter().find(|o| o.name() == name).ok_or_else(|| {
        let names: Vec<_> = outlets.iter().map(|o| o.name().to_string()).collect();
        format!(
            "has no {} named '{name}' (it has {names:?})",
            if inputs { "input" } else { "output" }
        )
    })?;
    match outlet.dtype() {
        ValueType::Tensor { ty, shape, .. } => {
            if *ty != TensorElementType::Float32 {
                return Err(format!("'{name}' is {ty:?}, expected float32"));
            }
            if shape.len() != 4 {
                return Err(format!(
                    "'{name}' has rank {}, expected 4 (NCHW)",
                    shape.len()
                ));
            }
            Ok(shape.to_vec())
        }
        other => Err(format!("'{name}' is {other:?}, expected a tensor")),
    }
}

/// Parses "WxH" (also "W,H", "[W, H]") into (width, height).
pub fn parse_input_size(s: &str) -> Option<(u32, u32)> {
    let nums: Vec<u32> = s
        .split(|c: char| !c.is_ascii_digit())
        .filter(|t| !t.is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()
        .ok()?;
    match nums[..] {
        [w, h] if w > 0 && h > 0 => Some((w, h)),
        _ => None,
    }
}

/// Reads the model's metadata and checks its inputs and outputs.
fn inspect(
    session: &Session,
    path: &Path,
    runtime_path: PathBuf,
    requested: Provider,
    provider: Provider,
    provider_note: Option<String>,
) -> Result<ModelInfo, DepthError> {
    let mismatch = |reason: String| DepthError::ModelMismatch {
        path: path.to_path_buf(),
        reason,
    };
    let rgb = tensor_shape(session, RGB_INPUT, true).map_err(mismatch)?;
    let prior = tensor_shape(session, PRIOR_INPUT, true).map_err(mismatch)?;
    let out = tensor_shape(session, DEPTH_OUTPUT, false).map_err(mismatch)?;
    for (name, shape, channels) in [
        (RGB_INPUT, &rgb, 3),
        (PRIOR_INPUT, &prior, 1),
        (DEPTH_OUTPUT, &out, 1),
    ] {
        if shape[1] >= 0 && shape[1] != channels {
            return Err(mismatch(format!(
                "'{name}' has {} channels, expected {channels}",
                shape[1]
            )));
        }
    }
    let static_size = (rgb[2] > 0 && rgb[3] > 0).then(|| (rgb[3] as u32, rgb[2] as u32));
    for (name, shape) in [(PRIOR_INPUT, &prior), (DEPTH_OUTPUT, &out)] {
        if let Some((w, h)) = static_size {
            let fits = |d: i64, want: u32| d < 0 || d == i64::from(want);
            if !fits(shape[2], h) || !fits(shape[3], w) {
                return Err(mismatch(format!(
                    "'{name}' is {:?} but 'rgb' is {rgb:?}",
                    shape
                )));
            }
        }
    }

    let metadata = session
        .metadata()
        .map_err(DepthError::ort("reading model metadata"))?;
    let meta_size = match metadata.custom(META_INPUT_SIZE) {
        Some(s) => Some(parse_input_size(&s).ok_or_else(|| {
            mismatch(format!(
                "{META_INPUT_SIZE} is '{s}', expected WxH such as 320x240"
            ))
        })?),
        None => None,
    };
    if let (Some(m), Some(s)) = (meta_size, static_size) {
        if m != s {
            return Err(mismatch(format!(
                "{META_INPUT_SIZE} says {}x{} but the graph's 'rgb' input is {}x{}",
                m.0, m.1, s.0, s.1
            )));
        }
    }
    let input_size = static_size.or(meta_size).unwrap_or(DEFAULT_INPUT_SIZE);
    let fixed_batch = (rgb[0] > 0).then_some(rgb[0] as usize);
    let name = metadata
        .custom(META_NAME)
        .or_else(|| metadata.name().filter(|n| !n.is_empty()))
        .or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "unknown".into());
    let version = metadata
        .custom(META_VERSION)
        .unwrap_or_else(|| "unknown".into());
    let structure_prior = metadata
        .custom(META_PRIOR)
        .is_some_and(|p| p.starts_with("structure"));
    Ok(ModelInfo {
        name,
        version,
        input_size,
        structure_prior,
        fixed_batch,
        requested_provider: requested,
        provider,
        provider_note,
        model_path: path.to_path_buf(),
        runtime_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_size_parses_w_by_h() {
        assert_eq!(parse_input_size("320x240"), Some((320, 240)));
        assert_eq!(parse_input_size("[320, 240]"), Some((320, 240)));
        assert_eq!(parse_input_size("320"), None);
        assert_eq!(parse_input_size("0x240"), None);
        assert_eq!(parse_input_size("1x2x3"), None);
    }

    #[test]
    fn missing_model_is_reported_before_loading_the_runtime() {
        let err = OrtBackend::new(&OrtConfig::new("/nonexistent/model.onnx")).unwrap_err();
        assert!(matches!(err, DepthError::ModelNotFound(_)), "{err}");
    }
}
