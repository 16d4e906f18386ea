//! Monocular metric depth: preprocessing, the model backend and postprocessing.
//!
//! The layers follow text-embeddings-inference's split, so the service can batch
//! frames and swap runtimes without touching the geometry:
//! - [`preprocess`](mod@preprocess): frames → one [`ModelInput`] batch at the model's resolution
//!   (RGB in NCHW and the plane prior), and the model's `depth_norm` back to metric
//!   [`DepthMap`]s at each frame's own resolution.
//! - [`DepthBackend`]: runs a batch. [`OrtBackend`] runs the ONNX model through ONNX
//!   Runtime, loaded at run time (see [`runtime`]).
//!
//! The model's tensor convention (shared with the Python training code):
//! - input `rgb`: f32 `[N,3,H,W]`, u8/255, RGB order;
//! - input `plane_prior`: f32 `[N,1,H,W]`, the depth of the reference plane divided
//!   by the camera's height above it, from the extrinsics alone;
//! - output `depth_norm`: f32 `[N,1,H,W]`, Z/h with h the camera's height above the
//!   reference plane; metric Z = depth_norm · h. Predicting Z/h keeps the network
//!   free of the scale ambiguity of a single image.

pub mod fusion;
pub mod ort_backend;
pub mod preprocess;
pub mod prior;
pub mod refine;
pub mod runtime;

use std::path::{Path, PathBuf};

use ndarray::Array4;
use serde::Serialize;

pub use ort_backend::{OrtBackend, OrtConfig};
pub use preprocess::{postprocess, preprocess, Frame, FrameMeta, ModelInput, PriorInput};
pub use prior::{CacheOutcome, PriorCache, StructurePrior};

/// Name of the model's RGB input.
pub const RGB_INPUT: &str = "rgb";
/// Name of the model's plane-prior input.
pub const PRIOR_INPUT: &str = "plane_prior";
/// Name of the model's output.
pub const DEPTH_OUTPUT: &str = "depth_norm";
/// Model resolution (width, height) when the model does not say otherwise.
pub const DEFAULT_INPUT_SIZE: (u32, u32) = (320, 240);
/// Where the CLI and the service look for the model by default.
pub const DEFAULT_MODEL_PATH: &str = "model/quaydepth.onnx";

/// The 4-neighbours of pixel `k` in a `w`-wide, `h`-tall image.
pub(crate) fn neighbours4(k: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (x, y) = (k % w, k / w);
    [
        (x > 0).then(|| k - 1),
        (x + 1 < w).then(|| k + 1),
        (y > 0).then(|| k - w),
        (y + 1 < h).then(|| k + w),
    ]
    .into_iter()
    .flatten()
}

/// 4-connected components of `mask` (row-major, `w` × `h`), as pixel index lists.
pub(crate) fn components4(mask: &[bool], w: usize, h: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if seen[start] || !mask[start] {
            continue;
        }
        let mut component = Vec::new();
        seen[start] = true;
        stack.push(start);
        while let Some(k) = stack.pop() {
            component.push(k);
            for q in neighbours4(k, w, h) {
                if mask[q] && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
        out.push(component);
    }
    out
}

/// Everything that can go wrong between a frame and its depth map.
///
/// Messages are one line each, as CONTRACT.md asks of the binary's errors.
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    /// `preprocess` was given no frames.
    #[error("empty batch: at least one frame is needed")]
    EmptyBatch,
    /// A frame the geometry cannot use (size, intrinsics, rotation); `index` is its place in the batch.
    #[error("frame {index}: {reason}")]
    InvalidFrame { index: usize, reason: String },
    /// h = camera z − plane z is not positive, so depth_norm has no scale.
    #[error("frame {index}: camera is {h:.3} m above the reference plane (camera z {camera_z}, plane z {plane_z}); it must be above it")]
    CameraBelowPlane {
        index: usize,
        h: f64,
        camera_z: f64,
        plane_z: f64,
    },
    /// No library at any searched path.
    #[error("ONNX Runtime library not found (looked for {}); run scripts/fetch-onnxruntime.sh or set ORT_DYLIB_PATH", list_paths(.searched))]
    RuntimeNotFound { searched: Vec<PathBuf> },
    /// ORT_DYLIB_PATH names a missing file (never silently ignored).
    #[error("ORT_DYLIB_PATH points to {}, which does not exist; run scripts/fetch-onnxruntime.sh or fix the variable", .0.display())]
    RuntimeEnvMissing(PathBuf),
    /// dlopen failed, or the library is older than ort's API level 31.
    #[error("cannot load ONNX Runtime from {}: {message}", path.display())]
    RuntimeLoad { path: PathBuf, message: String },
    /// A second library was asked for; ONNX Runtime is loaded once per process.
    #[error("ONNX Runtime was already loaded from {}; cannot switch to {} in the same process", loaded.display(), requested.display())]
    RuntimeConflict { loaded: PathBuf, requested: PathBuf },
    /// The .onnx path does not exist.
    #[error("model file {} not found", .0.display())]
    ModelNotFound(PathBuf),
    /// The graph loads but breaks the tensor convention (names, types, shapes, metadata).
    #[error("model {}: {reason}", path.display())]
    ModelMismatch { path: PathBuf, reason: String },
    /// ONNX Runtime rejected the file (not ONNX, unsupported operator, CUDA failure on CPU retry).
    #[error("cannot load model {}: {message}", path.display())]
    ModelLoad { path: PathBuf, message: String },
    /// A batch whose resolution or size the model cannot take.
    #[error("batch does not fit the model: {0}")]
    InvalidBatch(String),
    /// A provider name other than cpu or cuda.
    #[error("unknown execution provider '{0}' (expected cpu or cuda)")]
    UnknownProvider(String),
    /// Any other ONNX Runtime failure; `context` says which step.
    #[error("{context}: {message}")]
    Ort {
        context: &'static str,
        message: String,
    },
    /// `depth_norm` came back with the wrong shape.
    #[error("model output has shape {got:?}, expected {expected:?}")]
    OutputShape {
        got: Vec<usize>,
        expected: Vec<usize>,
    },
    /// A DepthMap whose data does not fill width × height.
    #[error("depth map is {got} values for {width}x{height}")]
    DepthSize { width: u32, height: u32, got: usize },
    /// Encoding or writing a depth image; the text only, as the error's source chain
    /// would repeat it.
    #[error("depth image: {0}")]
    Image(String),
}

impl DepthError {
    /// True when the caller's frame or camera is at fault (HTTP 400 / INVALID_ARGUMENT),
    /// false for model, runtime and server faults.
    pub fn is_invalid_input(&self) -> bool {
        matches!(
            self,
            DepthError::EmptyBatch
                | DepthError::InvalidFrame { .. }
                | DepthError::CameraBelowPlane { .. }
        )
    }

    /// Wraps an ort error; ort's errors hold a raw status pointer and are not `Send`,
    /// so only the message is kept.
    pub(crate) fn ort<R>(context: &'static str) -> impl FnOnce(ort::Error<R>) -> Self {
        move |e| DepthError::Ort {
            context,
            message: e.message().replace('\n', " "),
        }
    }
}

fn list_paths(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Where the model runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Provider {
    /// ONNX Runtime's default CPU execution provider.
    #[default]
    Cpu,
    /// NVIDIA GPUs through the CUDA execution provider (needs the onnxruntime-gpu build).
    Cuda,
}

impl std::str::FromStr for Provider {
    type Err = DepthError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "cpu" => Ok(Provider::Cpu),
            "cuda" | "gpu" => Ok(Provider::Cuda),
            _ => Err(DepthError::UnknownProvider(s.to_string())),
        }
    }
}

impl std::fmt::Display for Provider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Provider::Cpu => "cpu",
            Provider::Cuda => "cuda",
        })
    }
}

/// What a loaded model is and how it runs; served by `GET /v1/model` and echoed in plans.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelInfo {
    /// `quaygrasp.name` from the model's metadata (else the graph name or file stem).
    pub name: String,
    /// `quaygrasp.version` from the model's metadata, "unknown" if absent.
    pub version: String,
    /// Model resolution (width, height) frames are resampled to.
    pub input_size: (u32, u32),
    /// The model was trained with the structure prior (metadata `quaygrasp.prior`
    /// starts with "structure"), so a request's workspace sharpens its input.
    pub structure_prior: bool,
    /// The graph's fixed batch size, if it has one; None means any batch size.
    pub fixed_batch: Option<usize>,
    /// The provider that was asked for.
    pub requested_provider: Provider,
    /// The provider actually in use (CPU after a CUDA fallback).
    pub provider: Provider,
    /// Why the requested provider is not in use, when it is not.
    pub provider_note: Option<String>,
    /// The model file, for logs and `/v1/model`.
    pub model_path: PathBuf,
    /// The ONNX Runtime library that runs it.
    pub runtime_path: PathBuf,
}

impl ModelInfo {
    /// One line for logs: what runs, where, and any provider fallback.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "model {} {} ({}x{}) from {} on {} (ONNX Runtime {})",
            self.name,
            self.version,
            self.input_size.0,
            self.input_size.1,
            self.model_path.display(),
            self.provider,
            self.runtime_path.display()
        );
        if let Some(note) = &self.provider_note {
            s.push_str("; ");
            s.push_str(note);
        }
        s
    }
}

/// Metric depth along the optical axis (Z, not ray length) for one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthMap {
    /// Width in pixels (the frame's own width).
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major depth in metres; 0.0 marks a pixel without a valid depth, as in png16_mm.
    pub data: Vec<f32>,
}

impl DepthMap {
    /// Depth at pixel (u, v), None outside the image or where invalid.
    pub fn get(&self, u: u32, v: u32) -> Option<f32> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let d = self.data[(v * self.width + u) as usize];
        (d > 0.0 && d.is_finite()).then_some(d)
    }

    /// Encodes as png16_mm: u16 millimetres, 0 where invalid or beyond 65.535 m (a
    /// clamped value would look like a real measurement).
    pub fn to_png16_mm(
        &self,
    ) -> Result<image::ImageBuffer<image::Luma<u16>, Vec<u16>>, DepthError> {
        let mm: Vec<u16> = self
            .data
            .iter()
            .map(|&d| {
                let mm = (f64::from(d) * 1000.0).round();
                if d.is_finite() && mm >= 1.0 && mm <= f64::from(u16::MAX) {
                    mm as u16
                } else {
                    0
                }
            })
            .collect();
        image::ImageBuffer::from_raw(self.width, self.height, mm).ok_or(DepthError::DepthSize {
            width: self.width,
            height: self.height,
            got: self.data.len(),
        })
    }

    /// Writes png16_mm to `path`.
    pub fn write_png16_mm(&self, path: &Path) -> Result<(), DepthError> {
        self.to_png16_mm()?
            .save_with_format(path, image::ImageFormat::Png)
            .map_err(|e| DepthError::Image(e.to_string()))
    }

    /// Decodes png16_mm (a 16-bit grey image in millimetres, 0 = none).
    pub fn from_png16_mm(img: &image::ImageBuffer<image::Luma<u16>, Vec<u16>>) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            data: img.as_raw().iter().map(|&mm| mm as f32 / 1000.0).collect(),
        }
    }
}

/// Runs the depth model on preprocessed batches.
///
/// `Send` so a backend can live on its own worker thread; `&mut self` because ONNX
/// Runtime's `run` needs exclusive access to the session.
pub trait DepthBackend: Send {
    /// The loaded model: its resolution and batch limits drive preprocessing.
    fn info(&self) -> &ModelInfo;

    /// Runs the model and returns `depth_norm` as `[N,1,H,W]` at model resolution.
    fn run(&mut self, batch: &ModelInput) -> Result<Array4<f32>, DepthError>;

    /// Runs the model and maps its output to metric depth at each frame's resolution.
    fn infer(&mut self, batch: &ModelInput) -> Result<Vec<DepthMap>, DepthError> {
        let depth_norm = self.run(batch)?;
        postprocess(batch, depth_norm.view())
    }
}

/// Frames in, metric depth maps out: the one code path the CLI and the service share.
pub fn predict(
    backend: &mut dyn DepthBackend,
    frames: &[Frame<'_>],
) -> Result<Vec<DepthMap>, DepthError> {
    let batch = preprocess(frames, backend.info().input_size)?;
    backend.infer(&batch)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png16_mm_round_trip_and_invalid() {
        let map = DepthMap {
            width: 3,
            height: 2,
            data: vec![1.2344, 0.0, f32::NAN, 70.0, -1.0, 0.0004],
        };
        let png = map.to_png16_mm().unwrap();
        assert_eq!(png.as_raw(), &vec![1234, 0, 0, 0, 0, 0]);
        let back = DepthMap::from_png16_mm(&png);
        assert_eq!(back.get(0, 0), Some(1.234));
        assert_eq!(back.get(1, 0), None);
        assert_eq!(back.get(3, 0), None);
    }

    #[test]
    fn png16_mm_rejects_wrong_size() {
        let map = DepthMap {
            width: 3,
            height: 2,
            data: vec![1.0; 5],
        };
        assert!(matches!(
            map.to_png16_mm(),
            Err(DepthError::DepthSize { .. })
        ));
    }

    #[test]
    fn summary_names_the_provider_and_any_fallback() {
        let mut info = ModelInfo {
            name: "quaydepth".into(),
            version: "1".into(),
            input_size: (320, 240),
            structure_prior: false,
            fixed_batch: None,
            requested_provider: Provider::Cuda,
            provider: Provider::Cpu,
            provider_note: Some("CUDA unavailable, using CPU: no GPU".into()),
            model_path: "m.onnx".into(),
            runtime_path: "/x/libonnxruntime.so".into(),
        };
        let s = info.summary();
        assert!(
            s.contains("on cpu") && s.contains("no GPU") && s.contains("320x240"),
            "{s}"
        );
        info.provider_note = None;
        assert!(!info.summary().contains(';'));
        assert!(DepthError::EmptyBatch.is_invalid_input());
        assert!(!DepthError::ModelNotFound("m".into()).is_invalid_input());
    }

    #[test]
    fn provider_parses() {
        assert_eq!("CPU".parse::<Provider>().unwrap(), Provider::Cpu);
        assert_eq!("cuda".parse::<Provider>().unwrap(), Provider::Cuda);
        assert!("tpu".parse::<Provider>().is_err());
    }
}
