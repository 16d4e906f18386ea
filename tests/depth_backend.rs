//! The ONNX Runtime depth backend end to end.
//!
//! These tests need the ONNX Runtime library: run `scripts/fetch-onnxruntime.sh`
//! first (CI does). Without it they fail, on purpose: a skipped backend test would
//! hide a service that cannot predict depth.
//!
//! - A toy model written here (depth_norm = (r + 0.1 g + 0.01 b) · plane_prior, as a
//!   1×1 Conv and a Mul) checks the ort plumbing, layouts, batching and the CLI
//!   without the trained model.
//! - `tests/fixtures/depth_ref/reference.json`, when present, holds PyTorch outputs
//!   of model/quaydepth.onnx's weights; the backend must match them within 1e-4.

use std::path::{Path, PathBuf};
use std::process::Command;

use image::{Rgb, RgbImage};
use ndarray::Array4;
use quaygrasp::camera::{CameraModel, RigidTransform};
use quaygrasp::depth::{
    self, preprocess, runtime, DepthBackend, DepthError, Frame, OrtBackend, OrtConfig, Provider,
};

const CHANNEL_WEIGHTS: [f32; 3] = [1.0, 0.1, 0.01];

/// Fails the test with the fix when the library is missing.
fn require_runtime() -> PathBuf {
    match runtime::locate(Provider::Cpu) {
        Ok(path) => path,
        Err(e) => panic!("{e}\n(the depth backend tests need ONNX Runtime; CI runs scripts/fetch-onnxruntime.sh before them)"),
    }
}

/// A minimal protobuf writer: enough of onnx.proto for the toy graph.
mod pb {
    pub fn varint(buf: &mut Vec<u8>, mut v: u64) {
        while v >= 0x80 {
            buf.push((v as u8) | 0x80);
            v >>= 7;
        }
        buf.push(v as u8);
    }
    pub fn int(buf: &mut Vec<u8>, field: u32, v: i64) {
        varint(buf, u64::from(field) << 3);
        varint(buf, v as u64);
    }
    pub fn bytes(buf: &mut Vec<u8>, field: u32, data: &[u8]) {
        varint(buf, (u64::from(field) << 3) | 2);
        varint(buf, data.len() as u64);
        buf.extend_from_slice(data);
    }
    pub fn msg(f: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
        let mut b = Vec::new();
        f(&mut b);
        b
    }
}

/// A dimension: a fixed size or a named dynamic one.
enum Dim {
    Fixed(i64),
    Named(&'static str),
}

fn value_info(name: &str, dims: &[Dim]) -> Vec<u8> {
    let shape = pb::msg(|b| {
        for d in dims {
            let dim = pb::msg(|b| match d {
                Dim::Fixed(v) => pb::int(b, 1, *v),
                Dim::Named(s) => pb::bytes(b, 2, s.as_bytes()),
            });
            pb::bytes(b, 1, &dim);
        }
    });
    let tensor_type = pb::msg(|b| {
        pb::int(b, 1, 1); // elem_type FLOAT
        pb::bytes(b, 2, &shape);
    });
    let type_proto = pb::msg(|b| pb::bytes(b, 1, &tensor_type));
    pb::msg(|b| {
        pb::bytes(b, 1, name.as_bytes());
        pb::bytes(b, 2, &type_proto);
    })
}

fn node(inputs: &[&str], outputs: &[&str], op: &str) -> Vec<u8> {
    pb::msg(|b| {
        for i in inputs {
            pb::bytes(b, 1, i.as_bytes());
        }
        for o in outputs {
            pb::bytes(b, 2, o.as_bytes());
        }
        pb::bytes(b, 4, op.as_bytes());
    })
}

/// Writes the toy model: `batch` None for a dynamic batch, `rgb_name` to break the convention.
fn toy_model(
    dir: &Path,
    file: &str,
    batch: Option<i64>,
    rgb_name: &str,
    metadata: &[(&str, &str)],
) -> PathBuf {
    let n = || batch.map_or(Dim::Named("N"), Dim::Fixed);
    let io = |name: &str, c: i64| {
        value_info(
            name,
            &[n(), Dim::Fixed(c), Dim::Fixed(240), Dim::Fixed(320)],
        )
    };
    let weights = pb::msg(|b| {
        for d in [1, 3, 1, 1] {
            pb::int(b, 1, d);
        }
        pb::int(b, 2, 1); // FLOAT
        pb::bytes(b, 8, b"w");
        let raw: Vec<u8> = CHANNEL_WEIGHTS
            .iter()
            .flat_map(|w| w.to_le_bytes())
            .collect();
        pb::bytes(b, 9, &raw);
    });
    let graph = pb::msg(|b| {
        pb::bytes(b, 1, &node(&[rgb_name, "w"], &["weighted"], "Conv"));
        pb::bytes(
            b,
            1,
            &node(&["weighted", "plane_prior"], &["depth_norm"], "Mul"),
        );
        pb::bytes(b, 2, b"toy");
        pb::bytes(b, 5, &weights);
        pb::bytes(b, 11, &io(rgb_name, 3));
        pb::bytes(b, 11, &io("plane_prior", 1));
        pb::bytes(b, 12, &io("depth_norm", 1));
    });
    let model = pb::msg(|b| {
        pb::int(b, 1, 8); // ir_version
        pb::bytes(b, 2, b"quaygrasp tests");
        pb::bytes(b, 7, &graph);
        let opset = pb::msg(|b| {
            pb::bytes(b, 1, b"");
            pb::int(b, 2, 17);
        });
        pb::bytes(b, 8, &opset);
        for (k, v) in metadata {
            let entry = pb::msg(|b| {
                pb::bytes(b, 1, k.as_bytes());
                pb::bytes(b, 2, v.as_bytes());
            });
            pb::bytes(b, 14, &entry);
        }
    });
    let path = dir.join(file);
    std::fs::write(&path, model).unwrap();
    path
}

const TOY_META: &[(&str, &str)] = &[
    ("quaygrasp.name", "toy"),
    ("quaygrasp.version", "0.0.1"),
    ("quaygrasp.input_size", "320x240"),
];

fn camera(width: u32, height: u32, pitch: f64, z: f64) -> CameraModel {
    let (s, c) = pitch.sin_cos();
    // Straight down, pitched about the camera's x axis.
    let rotation = [[1.0, 0.0, 0.0], [0.0, -c, s], [0.0, -s, -c]];
    let scale = width as f64 / 320.0;
    CameraModel {
        width,
        height,
        fx: 260.0 * scale,
        fy: 260.0 * scale,
        cx: (width as f64 - 1.0) / 2.0,
        cy: (height as f64 - 1.0) / 2.0,
        camera_to_world: RigidTransform {
            rotation,
            translation: [0.5, -0.2, z],
        },
    }
}

fn pattern(width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        Rgb([(x % 251) as u8, (y % 241) as u8, ((x + 3 * y) % 256) as u8])
    })
}

/// What the toy model computes, from the batch's own tensors.
fn toy_expected(batch: &depth::ModelInput) -> Array4<f32> {
    let (n, _, h, w) = batch.rgb.dim();
    Array4::from_shape_fn((n, 1, h, w), |(i, _, y, x)| {
        let s: f32 = (0..3)
            .map(|c| CHANNEL_WEIGHTS[c] * batch.rgb[[i, c, y, x]])
            .sum();
        s * batch.plane_prior[[i, 0, y, x]]
    })
}

fn max_abs_diff(a: &Array4<f32>, b: &Array4<f32>) -> f32 {
    a.iter()
        .zip(b.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn runtime_library_is_found() {
    let path = require_runtime();
    assert!(path.is_absolute(), "{}", path.display());
}

#[test]
fn toy_model_runs_a_batch_through_ort() {
    require_runtime();
    let dir = tempfile::tempdir().unwrap();
    let model = toy_model(dir.path(), "toy.onnx", None, "rgb", TOY_META);
    let mut config = OrtConfig::new(&model);
    config.intra_threads = Some(1);
    let mut backend = OrtBackend::new(&config).unwrap();
    let info = backend.info().clone();
    assert_eq!(
        (info.name.as_str(), info.version.as_str()),
        ("toy", "0.0.1")
    );
    assert_eq!(info.input_size, (320, 240));
    assert_eq!(info.fixed_batch, None);
    assert_eq!(info.provider, Provider::Cpu);

    // One frame at model resolution, one twice as large (resized on the way in and out).
    let (img_a, cam_a) = (pattern(320, 240), camera(320, 240, 0.0, 18.0));
    let (img_b, cam_b) = (pattern(640, 480), camera(640, 480, 0.35, 12.0));
    let frames = [
        Frame::new(&img_a, &cam_a, 0.0).unwrap(),
        Frame::new(&img_b, &cam_b, 2.0).unwrap(),
    ];
    let batch = preprocess(&frames, info.input_size).unwrap();
    let out = backend.run(&batch).unwrap();
    assert_eq!(out.shape(), &[2, 1, 240, 320]);
    let diff = max_abs_diff(&out, &toy_expected(&batch));
    assert!(
        diff <= 1e-5,
        "ORT output differs from the toy graph by {diff}"
    );

    let maps = backend.infer(&batch).unwrap();
    assert_eq!((maps[0].width, maps[0].height), (320, 240));
    assert_eq!((maps[1].width, maps[1].height), (640, 480));
    // Frame 0 is at model resolution: metric = depth_norm · 18 exactly as computed.
    let z = maps[0].get(100, 50).unwrap();
    assert!((z - out[[0, 0, 50, 100]] * 18.0).abs() < 1e-5);
    // `predict` is the same path from frames.
    let again = depth::predict(&mut backend, &frames).unwrap();
    assert_eq!(again, maps);
}

#[test]
fn fixed_batch_model_runs_in_chunks() {
    require_runtime();
    let dir = tempfile::tempdir().unwrap();
    let model = toy_model(dir.path(), "toy_b1.onnx", Some(1), "rgb", &[]);
    let mut backend = OrtBackend::new(&OrtConfig::new(&model)).unwrap();
    assert_eq!(backend.info().fixed_batch, Some(1));
    // No metadata: size from the graph, name from the file.
    assert_eq!(backend.info().input_size, (320, 240));
    assert_eq!(backend.info().version, "unknown");
    let imgs: Vec<_> = (0..3u32)
        .map(|i| {
            RgbImage::from_fn(320, 240, |x, y| {
                Rgb([((x + 40 * i) % 256) as u8, (y % 256) as u8, (i * 90) as u8])
            })
        })
        .collect();
    let cams: Vec<_> = (0..3)
        .map(|i| camera(320, 240, 0.1 * i as f64, 10.0))
        .collect();
    let frames: Vec<_> = imgs
        .iter()
        .zip(&cams)
        .map(|(im, c)| Frame::new(im, c, 0.0).unwrap())
        .collect();
    let batch = preprocess(&frames, (320, 240)).unwrap();
    let out = backend.run(&batch).unwrap();
    assert!(max_abs_diff(&out, &toy_expected(&batch)) <= 1e-5);
}

#[test]
fn wrong_models_are_clear_errors() {
    require_runtime();
    let dir = tempfile::tempdir().unwrap();
    let renamed = toy_model(dir.path(), "renamed.onnx", None, "image", TOY_META);
    let err = OrtBackend::new(&OrtConfig::new(&renamed)).unwrap_err();
    assert!(matches!(err, DepthError::ModelMismatch { .. }), "{err}");
    assert!(err.to_string().contains("'rgb'"), "{err}");

    let contradicting = toy_model(
        dir.path(),
        "size.onnx",
        None,
        "rgb",
        &[("quaygrasp.input_size", "640x480")],
    );
    let err = OrtBackend::new(&OrtConfig::new(&contradicting)).unwrap_err();
    assert!(err.to_string().contains("640x480"), "{err}");

    let garbage = dir.path().join("garbage.onnx");
    std::fs::write(&garbage, b"not a model").unwrap();
    let err = OrtBackend::new(&OrtConfig::new(&garbage)).unwrap_err();
    assert!(matches!(err, DepthError::ModelLoad { .. }), "{err}");
    assert!(!err.to_string().contains('\n'));
}

#[test]
fn cuda_request_reports_the_provider_in_use() {
    require_runtime();
    let dir = tempfile::tempdir().unwrap();
    let model = toy_model(dir.path(), "toy.onnx", None, "rgb", TOY_META);
    let mut config = OrtConfig::new(&model);
    config.provider = Provider::Cuda;
    let mut backend = OrtBackend::new(&config).unwrap();
    let info = backend.info().clone();
    assert_eq!(info.requested_provider, Provider::Cuda);
    match info.provider {
        // The CPU build (or a machine without a GPU): a fallback with its reason.
        Provider::Cpu => {
            let note = info
                .provider_note
                .as_deref()
                .expect("a CUDA fallback must say why");
            assert!(note.contains("CUDA"), "{note}");
        }
        Provider::Cuda => assert_eq!(info.provider_note, None),
    }
    eprintln!(
        "cuda requested: provider {} ({:?})",
        info.provider, info.provider_note
    );
    let img = pattern(320, 240);
    let cam = camera(320, 240, 0.2, 15.0);
    let batch = preprocess(&[Frame::new(&img, &cam, 0.0).unwrap()], (320, 240)).unwrap();
    let out = backend.run(&batch).unwrap();
    // TF32 or reordered sums on a GPU stay well inside this.
    assert!(max_abs_diff(&out, &toy_expected(&batch)) <= 1e-3);
}

#[test]
fn cli_writes_png16_mm_at_the_rgb_resolution() {
    require_runtime();
    let dir = tempfile::tempdir().unwrap();
    let model = toy_model(dir.path(), "toy.onnx", None, "rgb", TOY_META);
    // Pure red: the toy's depth_norm is 1.0 · prior, and a downward camera's prior is 1,
    // so every pixel is at Z = h = 18 − 1.5 m.
    RgbImage::from_pixel(640, 480, Rgb([255, 0, 0]))
        .save(dir.path().join("rgb.png"))
        .unwrap();
    let cam = camera(640, 480, 0.0, 18.0);
    let scene = serde_json::json!({
        "scenario": "hold",
        "camera": cam,
        "structure": {"floor_z": 1.5},
    });
    std::fs::write(dir.path().join("scene.json"), scene.to_string()).unwrap();
    let out = dir.path().join("depth.png");
    let status = Command::new(env!("CARGO_BIN_EXE_quaygrasp"))
        .args(["depth", "--threads", "1", "--rgb"])
        .arg(dir.path().join("rgb.png"))
        .arg("--camera")
        .arg(dir.path().join("scene.json"))
        .arg("--out")
        .arg(&out)
        .arg("--model")
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let png = image::open(&out).unwrap();
    assert_eq!(png.color(), image::ColorType::L16);
    let png = png.into_luma16();
    assert_eq!(png.dimensions(), (640, 480));
    assert!(
        png.pixels().all(|p| p[0] == 16500),
        "{:?}",
        png.get_pixel(0, 0)
    );

    // A bad input: non-zero exit and one line on stderr.
    let bad = Command::new(env!("CARGO_BIN_EXE_quaygrasp"))
        .args(["depth", "--rgb", "/nonexistent.png", "--camera"])
        .arg(dir.path().join("scene.json"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("--rgb"), "{stderr}");
}

#[test]
fn reference_fixture_matches_pytorch() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("tests/fixtures/depth_ref");
    let reference_path = fixture.join("reference.json");
    if !reference_path.exists() {
        eprintln!(
            "no {}: nothing to compare against yet",
            reference_path.display()
        );
        return;
    }
    require_runtime();
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&reference_path).unwrap()).unwrap();
    let model = root.join(
        reference["model"]
            .as_str()
            .unwrap_or(depth::DEFAULT_MODEL_PATH),
    );
    assert!(
        model.is_file(),
        "{} is missing; the fixture was made from it",
        model.display()
    );
    let tolerance = reference["tolerance"].as_f64().unwrap_or(1e-4).min(1e-4) as f32;

    let mut backend = OrtBackend::new(&OrtConfig::new(&model)).unwrap();
    let size = backend.info().input_size;
    if let Some(s) = reference["input_size"].as_array() {
        assert_eq!(
            [size.0 as u64, size.1 as u64].to_vec(),
            s.iter().filter_map(|v| v.as_u64()).collect::<Vec<_>>()
        );
    }

    let entries = reference["frames"]
        .as_array()
        .expect("reference.json has frames");
    assert!(!entries.is_empty());
    let mut images = Vec::new();
    let mut cameras = Vec::new();
    // Hold frames carry their workspace: a structure-prior model sees the empty hold.
    let structures: Vec<Option<depth::StructurePrior>> = entries
        .iter()
        .map(|e| {
            serde_json::from_value::<Option<quaygrasp::grasp::Workspace>>(e["workspace"].clone())
                .unwrap()
                .filter(|_| backend.info().structure_prior)
                .map(|w| depth::StructurePrior::new(&w))
        })
        .collect();
    for e in entries {
        let file = fixture.join(e["file"].as_str().unwrap());
        images.push(
            image::open(&file)
                .unwrap_or_else(|err| panic!("{}: {err}", file.display()))
                .to_rgb8(),
        );
        cameras.push((
            serde_json::from_value::<CameraModel>(e["camera"].clone()).unwrap(),
            e["plane_z"].as_f64().unwrap(),
        ));
    }
    let frames: Vec<_> = images
        .iter()
        .zip(&cameras)
        .zip(&structures)
        .map(|((img, (cam, plane_z)), structure)| {
            let frame = Frame::new(img, cam, *plane_z).unwrap();
            match structure {
                Some(s) => frame.with_structure(s),
                None => frame,
            }
        })
        .collect();
    // All frames as one batch: batching must not change any frame's result.
    let batch = preprocess(&frames, size).unwrap();
    let out = backend.run(&batch).unwrap();

    let samples = |v: &serde_json::Value| -> Vec<(usize, f32)> {
        v.as_array()
            .map(|a| {
                a.iter()
                    .map(|p| {
                        (
                            p[0].as_u64().unwrap() as usize,
                            p[1].as_f64().unwrap() as f32,
                        )
                    })
                    .collect()
            })
            .unwrap_or_default()
    };
    let mut worst = 0.0f32;
    let mut report = Vec::new();
    for (n, e) in entries.iter().enumerate() {
        let h = e["h"].as_f64().unwrap();
        assert!(
            (batch.frames[n].h - h).abs() < 1e-9,
            "frame {n}: h {} vs {h}",
            batch.frames[n].h
        );
        let prior = batch.plane_prior.index_axis(ndarray::Axis(0), n);
        let prior = prior.as_slice().unwrap();
        for (i, want) in samples(&e["plane_prior"]) {
            assert!(
                (prior[i] - want).abs() <= 1e-6,
                "frame {n} prior[{i}] {} vs {want}",
                prior[i]
            );
        }
        let got = out.index_axis(ndarray::Axis(0), n);
        let got = got.as_slice().unwrap();
        let refs = samples(&e["depth_norm"]);
        assert!(!refs.is_empty(), "frame {n} has no depth_norm samples");
        let frame_worst = refs
            .iter()
            .map(|&(i, want)| (got[i] - want).abs())
            .fold(0.0, f32::max);
        report.push(format!(
            "{}: {frame_worst:.2e}",
            e["file"].as_str().unwrap()
        ));
        worst = worst.max(frame_worst);
    }
    eprintln!("max |ort - pytorch| per frame: {}", report.join(", "));
    assert!(
        worst <= tolerance,
        "ORT differs from PyTorch by up to {worst} (> {tolerance}); per frame: {}",
        report.join(", ")
    );
}
