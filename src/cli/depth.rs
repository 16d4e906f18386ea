//! `quaygrasp depth`: metric depth for one frame through the service's code path,
//! written as png16_mm at the RGB's resolution.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::Value;

use crate::camera::CameraModel;
use crate::depth::{self, DepthBackend, Frame, OrtBackend, OrtConfig, Provider, StructurePrior};
use crate::grasp::Workspace;
use crate::sim::scene::HoldStructure;

#[derive(Args, Debug)]
pub struct DepthArgs {
    /// RGB frame (PNG or JPEG).
    #[arg(long)]
    rgb: PathBuf,
    /// scene.json (its `camera` object is used) or a file holding just the camera object.
    #[arg(long)]
    camera: PathBuf,
    /// Output depth image: 16-bit PNG in millimetres, 0 = no depth.
    #[arg(long)]
    out: PathBuf,
    /// The ONNX depth model.
    #[arg(long, default_value = depth::DEFAULT_MODEL_PATH)]
    model: PathBuf,
    /// World z of the reference plane (hold floor or table top) that scales the
    /// prediction. Default: scene.json's structure.floor_z or table_z; 0 for a bare camera file.
    #[arg(long, allow_hyphen_values = true)]
    plane_z: Option<f64>,
    /// ONNX Runtime intra-op threads (default: ONNX Runtime's choice).
    #[arg(long)]
    threads: Option<usize>,
    /// Execution provider: cpu or cuda (falls back to cpu with a warning).
    #[arg(long, default_value = "cpu", value_parser = parse_provider)]
    provider: Provider,
}

fn parse_provider(s: &str) -> Result<Provider, String> {
    s.parse().map_err(|e: depth::DepthError| e.to_string())
}

pub fn run(args: DepthArgs) -> Result<()> {
    let rgb = image::ImageReader::open(&args.rgb)
        .with_context(|| format!("cannot open --rgb {}", args.rgb.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read --rgb {}", args.rgb.display()))?
        .decode()
        .with_context(|| format!("cannot decode --rgb {}", args.rgb.display()))?
        .to_rgb8();
    let (camera, scene_plane_z, workspace) = load_camera(&args.camera, rgb.dimensions())?;
    let plane_z = args.plane_z.or(scene_plane_z).unwrap_or(0.0);
    if (camera.width, camera.height) != rgb.dimensions() {
        bail!(
            "--camera is calibrated for {}x{} but --rgb is {}x{}",
            camera.width,
            camera.height,
            rgb.width(),
            rgb.height()
        );
    }
    // Checked before the model loads, so a bad plane fails fast with its own message.
    let camera_z = camera.camera_to_world.translation[2];
    let h = camera_z - plane_z;
    if h.is_nan() || h <= 0.0 {
        bail!(
            "the camera (z {camera_z}) must be above the reference plane (z {plane_z}, from --plane-z or the scene's floor/table): depth is scaled by the height between them"
        );
    }
    let mut frame = Frame::new(&rgb, &camera, plane_z)?;

    let config = OrtConfig {
        model_path: args.model.clone(),
        intra_threads: args.threads,
        provider: args.provider,
        runtime_path: None,
    };
    let mut backend = OrtBackend::new(&config)?;
    let info = backend.info();
    // A scene.json's hold, for a model trained with the structure prior (an explicit
    // --plane-z asks for the plane prior).
    let structure = workspace
        .filter(|_| info.structure_prior && args.plane_z.is_none())
        .map(|w| StructurePrior::new(&w));
    if let Some(s) = &structure {
        frame = frame.with_structure(s);
    }
    // A CUDA fallback is a warning: the run succeeds, but not where it was asked to.
    let level = if info.provider_note.is_some() {
        "warning"
    } else {
        "depth"
    };
    eprintln!("{level}: {}", info.summary());
    let maps = depth::predict(&mut backend, &[frame])?;
    let map = maps.first().context("the model returned no depth map")?;
    map.write_png16_mm(&args.out)
        .with_context(|| format!("cannot write --out {}", args.out.display()))?;
    Ok(())
}

/// Reads `--camera`: a scene.json (camera under `camera`, plane height from
/// `structure.floor_z`, or `table_z` for a bench) or a bare camera object. A bare camera may omit
/// width and height (plan requests do); they are then the RGB's.
fn load_camera(
    path: &Path,
    rgb_size: (u32, u32),
) -> Result<(CameraModel, Option<f64>, Option<Workspace>)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read --camera {}", path.display()))?;
    let value: Value = serde_json::from_str(&text)
        .with_context(|| format!("--camera {} is not valid JSON", path.display()))?;
    let workspace = value
        .get("structure")
        .and_then(|s| serde_json::from_value::<HoldStructure>(s.clone()).ok())
        .map(|s| Workspace::from(&s));
    let (mut camera, plane_z) = match value.get("camera") {
        Some(camera) => {
            let plane_z =
                scene_plane_z(&value).with_context(|| format!("--camera {}", path.display()))?;
            (camera.clone(), Some(plane_z))
        }
        None => (value, None),
    };
    let Some(fields) = camera.as_object_mut() else {
        bail!(
            "--camera {}: the camera must be a JSON object",
            path.display()
        );
    };
    fields.entry("width").or_insert(rgb_size.0.into());
    fields.entry("height").or_insert(rgb_size.1.into());
    let camera: CameraModel = serde_json::from_value(camera)
        .with_context(|| format!("--camera {}: invalid camera", path.display()))?;
    Ok((camera, plane_z, workspace))
}

/// The reference plane of a scene.json: the hold's floor (tank top) or the bench's
/// table, looked up as the training code does (model/quaydepth/geometry.py).
fn scene_plane_z(scene: &Value) -> Result<f64> {
    let floor = scene.pointer("/structure/floor_z");
    let bench = scene.get("scenario").and_then(Value::as_str) == Some("bench");
    let value = match floor {
        Some(v) if !bench => Some(v),
        _ => ["/table_z", "/structure/table_z", "/table/z"]
            .into_iter()
            .find_map(|p| scene.pointer(p)),
    };
    match value {
        Some(v) => v
            .as_f64()
            .with_context(|| format!("reference plane height {v} is not a number")),
        None => bail!("scene.json has neither structure.floor_z nor table_z; pass --plane-z"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const CAMERA: &str = r#"{"width": 320, "height": 240, "fx": 260, "fy": 260, "cx": 159.5, "cy": 119.5,
        "camera_to_world": {"rotation": [[1,0,0],[0,-1,0],[0,0,-1]], "translation": [0, 0, 18.0]}}"#;

    #[test]
    fn scene_json_gives_camera_and_floor() {
        let dir = tempfile::tempdir().unwrap();
        let scene = format!(
            r#"{{"scenario": "hold", "camera": {CAMERA}, "structure": {{"floor_z": 0.5}}}}"#
        );
        let (cam, plane, _) = load_camera(&write(&dir, "scene.json", &scene), (320, 240)).unwrap();
        assert_eq!((cam.width, cam.fx), (320, 260.0));
        assert_eq!(plane, Some(0.5));
        let bench = format!(r#"{{"scenario": "bench", "camera": {CAMERA}, "table_z": 0.75}}"#);
        let (_, plane, _) = load_camera(&write(&dir, "bench.json", &bench), (320, 240)).unwrap();
        assert_eq!(plane, Some(0.75));
        let table =
            format!(r#"{{"scenario": "bench", "camera": {CAMERA}, "table": {{"z": 0.7}}}}"#);
        let (_, plane, _) = load_camera(&write(&dir, "table.json", &table), (320, 240)).unwrap();
        assert_eq!(plane, Some(0.7));
        let neither = format!(r#"{{"camera": {CAMERA}}}"#);
        let err = load_camera(&write(&dir, "n.json", &neither), (320, 240)).unwrap_err();
        assert!(format!("{err:#}").contains("--plane-z"));
    }

    #[test]
    fn bare_camera_may_omit_its_size() {
        let dir = tempfile::tempdir().unwrap();
        let (cam, plane, _) = load_camera(&write(&dir, "cam.json", CAMERA), (1, 1)).unwrap();
        assert_eq!((cam.width, cam.height, plane), (320, 240, None));
        let bare = r#"{"fx": 260, "fy": 260, "cx": 159.5, "cy": 119.5,
            "camera_to_world": {"rotation": [[1,0,0],[0,-1,0],[0,0,-1]], "translation": [0, 0, 18]}}"#;
        let (cam, _, _) = load_camera(&write(&dir, "bare.json", bare), (640, 480)).unwrap();
        assert_eq!((cam.width, cam.height), (640, 480));
    }

    #[test]
    fn bad_camera_files_are_one_line_errors() {
        let dir = tempfile::tempdir().unwrap();
        for text in ["not json", "[1, 2]", r#"{"fx": 1}"#] {
            let err = load_camera(&write(&dir, "bad.json", text), (320, 240)).unwrap_err();
            assert!(format!("{err:#}").contains("--camera"), "{err:#}");
        }
        assert!(load_camera(Path::new("/nonexistent.json"), (1, 1)).is_err());
    }
}
