//! `quaygrasp plan`: one frame from files through the service's pipeline; the
//! plan JSON goes to stdout.

use crate::batcher::{BatchConfig, Batcher};
use crate::config::ServeConfig;
use crate::frame::{DecodeLimits, EncodedImage};
use crate::grasp::{GripperSpec, Workspace};
use crate::service::{self, Engine, EngineConfig, RawCamera, RawPlanRequest};
use anyhow::{Context, Result};
use clap::Args;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct PlanArgs {
    /// RGB frame (PNG or JPEG). Without it, --depth alone is planned on.
    #[arg(long)]
    rgb: Option<PathBuf>,
    /// Sensor depth: 16-bit PNG in millimetres (fused with the prediction when --rgb is given).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Metres per count of the --depth PNG, for sensors that do not write millimetres
    /// (the ARC frames in tests/fixtures/realdata: 0.0001).
    #[arg(long, default_value_t = 0.001)]
    depth_unit: f64,
    /// scene.json (its camera, and its gripper, structure and floor when present) or a camera object.
    #[arg(long)]
    camera: PathBuf,
    /// Gripper JSON ({max_opening, jaw_width, finger_depth}); default scene.json's.
    #[arg(long)]
    gripper: Option<PathBuf>,
    /// The ONNX depth model.
    #[arg(long, default_value = crate::depth::DEFAULT_MODEL_PATH)]
    model: PathBuf,
    /// Grasps to print.
    #[arg(long, default_value_t = 5)]
    max_grasps: u32,
    /// Height of one unit load, metres, from the stowage plan (the request's
    /// `unit_height_m`): with measured depth, stacks are gripped within their top unit.
    #[arg(long)]
    unit_height: Option<f64>,
    /// ONNX Runtime intra-op threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

fn read_json(path: &Path, what: &str) -> Result<Value> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read {what} {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{what} {} is not JSON", path.display()))
}

fn encoded(path: &Path, encoding: &str) -> Result<EncodedImage> {
    let data = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let encoding = match encoding {
        "auto" if data.starts_with(&[0xFF, 0xD8]) => "jpeg",
        "auto" => "png",
        e => e,
    };
    Ok(EncodedImage {
        encoding: encoding.into(),
        data,
        ..Default::default()
    })
}

/// A 16-bit depth PNG in `unit` metres per count: as it is in millimetres,
/// otherwise converted to float metres (0 stays "no reading").
fn depth_file(path: &Path, unit: f64) -> Result<EncodedImage> {
    anyhow::ensure!(
        unit.is_finite() && unit > 0.0,
        "--depth-unit must be a positive number of metres, got {unit}"
    );
    if unit == 0.001 {
        return encoded(path, "png16_mm");
    }
    let img = image::open(path)
        .with_context(|| format!("cannot decode {}", path.display()))?
        .into_luma16();
    Ok(EncodedImage {
        encoding: "f32_m".into(),
        data: img
            .pixels()
            .flat_map(|p| ((p.0[0] as f64 * unit) as f32).to_le_bytes())
            .collect(),
        width: img.width(),
        height: img.height(),
        stride: 0,
    })
}

/// The plan request these files make, from a scene.json or bare camera object;
/// the depth PNG counts `depth_unit` metres.
pub fn request_from_files(
    rgb: Option<&Path>,
    depth: Option<&Path>,
    depth_unit: f64,
    camera: &Value,
    gripper: Option<Value>,
    max_grasps: u32,
) -> Result<RawPlanRequest> {
    let cam = camera.get("camera").unwrap_or(camera);
    let c2w = &cam["camera_to_world"];
    let num = |v: &Value, k: &str| {
        v[k].as_f64()
            .with_context(|| format!("camera.{k} is missing or not a number"))
    };
    let rotation: Vec<f64> = c2w["rotation"]
        .as_array()
        .into_iter()
        .flatten()
        .flat_map(|r| r.as_array().into_iter().flatten().filter_map(Value::as_f64))
        .collect();
    let translation: Vec<f64> = c2w["translation"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(Value::as_f64)
        .collect();
    let raw_camera = RawCamera {
        fx: num(cam, "fx")?,
        fy: num(cam, "fy")?,
        cx: num(cam, "cx")?,
        cy: num(cam, "cy")?,
        rotation,
        translation,
    };
    let gripper: GripperSpec = match gripper.or_else(|| camera.get("gripper").cloned()) {
        Some(g) => serde_json::from_value(g).context("gripper")?,
        None => anyhow::bail!("no gripper: pass --gripper or a scene.json that has one"),
    };
    let structure = camera.get("structure");
    let workspace = structure.and_then(|s| {
        Some(Workspace {
            hold_min: serde_json::from_value::<[f64; 3]>(s["hold"]["min"].clone()).ok()?,
            hold_max: serde_json::from_value::<[f64; 3]>(s["hold"]["max"].clone()).ok()?,
            hatch_min: serde_json::from_value::<[f64; 2]>(s["hatch"]["min"].clone()).ok()?,
            hatch_max: serde_json::from_value::<[f64; 2]>(s["hatch"]["max"].clone()).ok()?,
            hatch_z: s["hatch"]["z"].as_f64()?,
        })
    });
    let floor_z = structure
        .and_then(|s| s["floor_z"].as_f64())
        .or_else(|| camera["table_z"].as_f64());
    Ok(RawPlanRequest {
        frame_id: rgb
            .or(depth)
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        rgb: rgb.map(|p| encoded(p, "auto")).transpose()?,
        depth: depth.map(|p| depth_file(p, depth_unit)).transpose()?,
        camera: Some(raw_camera),
        gripper: Some(gripper),
        workspace,
        floor_z,
        max_grasps: Some(max_grasps),
        unit_height_m: None,
    })
}

pub fn run(args: PlanArgs) -> Result<()> {
    anyhow::ensure!(
        args.rgb.is_some() || args.depth.is_some(),
        "pass --rgb, --depth or both"
    );
    let camera = read_json(&args.camera, "--camera")?;
    let gripper = args
        .gripper
        .as_deref()
        .map(|p| read_json(p, "--gripper"))
        .transpose()?;
    let mut raw = request_from_files(
        args.rgb.as_deref(),
        args.depth.as_deref(),
        args.depth_unit,
        &camera,
        gripper,
        args.max_grasps,
    )?;
    raw.unit_height_m = args.unit_height;
    let plan = if args.rgb.is_none() {
        // Depth only: no model to load; the same validation and planner.
        let decoded = service::request::validate(raw, &DecodeLimits::default(), 5)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let planned =
            service::reconstruct_and_plan(decoded, None).map_err(|e| anyhow::anyhow!("{e}"))?;
        serde_json::json!({"frame_id": planned.frame_id, "grasps": planned.grasps, "depth_source": planned.source, "frame": "world"})
    } else {
        let config = ServeConfig {
            model: args.model.clone(),
            intra_op_threads: args.threads,
            max_batch_size: 1,
            ..Default::default()
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()?;
        runtime.block_on(async {
            let backends = super::serve::load_backends(&config)?;
            let model = backends[0].info().clone();
            let batcher = Batcher::start(
                BatchConfig {
                    max_batch_size: 1,
                    max_queue_delay: config.max_queue_delay(),
                    max_queue_size: 1,
                },
                backends,
            );
            let engine = Arc::new(Engine::new(
                EngineConfig {
                    max_timeout: std::time::Duration::from_secs(120),
                    ..Default::default()
                },
                batcher,
                model,
            ));
            let deadline = tokio::time::Instant::now() + std::time::Duration::from_secs(120);
            let plan = engine
                .plan(raw, deadline)
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            Ok::<_, anyhow::Error>(serde_json::to_value(plan)?)
        })?
    };
    println!("{}", serde_json::to_string_pretty(&plan)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Value {
        serde_json::json!({
            "camera": {"fx": 600.0, "fy": 600.0, "cx": 1.5, "cy": 0.5,
                       "camera_to_world": {"rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]],
                                           "translation": [0, 0, 1.0]}},
            "gripper": {"max_opening": 0.085, "jaw_width": 0.022, "finger_depth": 0.0375}
        })
    }

    /// A 4 × 2 depth PNG of counts 0, 5000, 10000, …
    fn depth_png(dir: &tempfile::TempDir) -> PathBuf {
        let counts: Vec<u16> = (0..8).map(|i| i * 5000).collect();
        let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(4, 2, counts).unwrap();
        let path = dir.path().join("depth.png");
        img.save(&path).unwrap();
        path
    }

    #[test]
    fn a_depth_png_in_another_unit_becomes_metres() {
        let dir = tempfile::tempdir().unwrap();
        let png = depth_png(&dir);
        let tenth_mm = request_from_files(None, Some(&png), 0.0001, &camera(), None, 5).unwrap();
        let d = tenth_mm.depth.unwrap();
        assert_eq!((d.encoding.as_str(), d.width, d.height), ("f32_m", 4, 2));
        let metres: Vec<f32> = d
            .data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        let expected: Vec<f32> = (0..8).map(|i| i as f32 * 0.5).collect();
        assert!(
            metres
                .iter()
                .zip(&expected)
                .all(|(a, b)| (a - b).abs() < 1e-6),
            "{metres:?}"
        );
        // Millimetres pass through as the PNG itself.
        let mm = request_from_files(None, Some(&png), 0.001, &camera(), None, 5).unwrap();
        assert_eq!(mm.depth.unwrap().encoding, "png16_mm");
        let bad = request_from_files(None, Some(&png), 0.0, &camera(), None, 5).unwrap_err();
        assert!(bad.to_string().contains("--depth-unit"), "{bad}");
    }
}
