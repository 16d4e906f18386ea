//! Request frames: simulated hold frames encoded once, before any timing starts.

use crate::cli::Encoding;
use anyhow::{Context, Result};
use base64::Engine as _;
use quaygrasp::api::pb;
use quaygrasp::sim::{self, Scenario, SceneSpec};
use std::io::Cursor;

/// One simulated frame with everything a request needs, already encoded.
pub struct Workframe {
    /// The simulated scene (camera, hold, gripper).
    pub frame: sim::Frame,
    /// The RGB as the request carries it (JPEG, PNG or raw RGB8 bytes).
    pub rgb: Vec<u8>,
    /// Sensor depth as png16_mm.
    pub depth_png: Vec<u8>,
    /// The encoding of `rgb`.
    pub encoding: Encoding,
}

/// Renders `count` hold frames of `size` (seed, index 0..count) with sensor depth.
pub fn frames(
    count: usize,
    size: (u32, u32),
    seed: u64,
    encoding: Encoding,
) -> Result<Vec<Workframe>> {
    let spec = SceneSpec {
        sensor: true,
        ..Default::default()
    };
    (0..count as u64)
        .map(|i| {
            let frame = sim::simulate(Scenario::Hold, seed, i, size.0, size.1, &spec);
            let im = &frame.images;
            let rgb = image::RgbImage::from_raw(im.width, im.height, im.rgb.clone())
                .context("simulator RGB of the wrong size")?;
            let bytes = match encoding {
                Encoding::Jpeg => {
                    let mut out = Vec::new();
                    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
                        .encode_image(&rgb)?;
                    out
                }
                Encoding::Png => {
                    let mut out = Vec::new();
                    rgb.write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png)?;
                    out
                }
                Encoding::Rgb8 => rgb.into_raw(),
            };
            let mm = sim::depth_to_mm(im.sensor_depth.as_ref().context("sensor depth")?);
            let depth =
                image::ImageBuffer::<image::Luma<u16>, _>::from_raw(im.width, im.height, mm)
                    .context("sensor depth of the wrong size")?;
            let mut depth_png = Vec::new();
            depth.write_to(&mut Cursor::new(&mut depth_png), image::ImageFormat::Png)?;
            Ok(Workframe {
                frame,
                rgb: bytes,
                depth_png,
                encoding,
            })
        })
        .collect()
}

fn raw_dims(f: &Workframe) -> (u32, u32) {
    match f.encoding {
        Encoding::Rgb8 => (f.frame.images.width, f.frame.images.height),
        _ => (0, 0),
    }
}

/// The gRPC plan request for a frame.
pub fn pb_request(f: &Workframe, with_depth: bool, timeout_ms: u64) -> pb::PlanRequest {
    let s = &f.frame.scene;
    let c = &s.camera;
    let (width, height) = raw_dims(f);
    pb::PlanRequest {
        frame_id: format!("loadtest-{}", s.index),
        rgb: Some(pb::Image {
            encoding: f.encoding.name().into(),
            data: f.rgb.clone().into(),
            width,
            height,
            stride: 0,
        }),
        depth: with_depth.then(|| pb::Image {
            encoding: "png16_mm".into(),
            data: f.depth_png.clone().into(),
            ..Default::default()
        }),
        camera: Some(pb::Camera {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            camera_to_world: Some(pb::RigidTransform {
                rotation: c
                    .camera_to_world
                    .rotation
                    .iter()
                    .flatten()
                    .copied()
                    .collect(),
                translation: c.camera_to_world.translation.to_vec(),
            }),
        }),
        gripper: Some(pb::Gripper {
            max_opening: s.gripper.max_opening,
            jaw_width: s.gripper.jaw_width,
            finger_depth: s.gripper.finger_depth,
            jaw_thickness: 0.0,
            // Unspecified, as in the load figures measured before `kind` existed.
            ..Default::default()
        }),
        workspace: s.structure.as_ref().map(|h| pb::Workspace {
            hold_min: h.hold.min.to_vec(),
            hold_max: h.hold.max.to_vec(),
            hatch_min: h.hatch.min.to_vec(),
            hatch_max: h.hatch.max.to_vec(),
            hatch_z: h.hatch.z,
        }),
        max_grasps: 5,
        timeout_ms: timeout_ms.min(u64::from(u32::MAX)) as u32,
        floor_z: s.structure.as_ref().map(|h| h.floor_z),
        unit_height_m: None,
    }
}

/// The contract's JSON plan request for a frame, serialised.
pub fn json_request(f: &Workframe, with_depth: bool, timeout_ms: u64) -> Vec<u8> {
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let s = &f.frame.scene;
    let c = &s.camera;
    let (width, height) = raw_dims(f);
    let mut v = serde_json::json!({
        "frame_id": format!("loadtest-{}", s.index),
        "rgb": {"encoding": f.encoding.name(), "data": b64(&f.rgb), "width": width, "height": height},
        "camera": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                   "camera_to_world": {"rotation": c.camera_to_world.rotation, "translation": c.camera_to_world.translation}},
        "gripper": {"max_opening": s.gripper.max_opening, "jaw_width": s.gripper.jaw_width, "finger_depth": s.gripper.finger_depth},
        "max_grasps": 5,
        "timeout_ms": timeout_ms,
    });
    if let Some(h) = &s.structure {
        v["workspace"] = serde_json::json!({"hold_min": h.hold.min, "hold_max": h.hold.max,
            "hatch_min": h.hatch.min, "hatch_max": h.hatch.max, "hatch_z": h.hatch.z});
        v["floor_z"] = serde_json::json!(h.floor_z);
    }
    if with_depth {
        v["depth"] = serde_json::json!({"encoding": "png16_mm", "data": b64(&f.depth_png)});
    }
    serde_json::to_vec(&v).expect("a JSON value serialises")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_carry_the_frame_as_encoded() {
        let fs = frames(1, (64, 48), 3, Encoding::Rgb8).unwrap();
        let r = pb_request(&fs[0], true, 1500);
        let rgb = r.rgb.as_ref().unwrap();
        assert_eq!(
            (rgb.encoding.as_str(), rgb.width, rgb.height),
            ("rgb8", 64, 48)
        );
        assert_eq!(rgb.data.len(), 64 * 48 * 3);
        assert_eq!(r.depth.as_ref().unwrap().encoding, "png16_mm");
        assert_eq!(r.timeout_ms, 1500);
        assert!(
            r.workspace.is_some() && r.floor_z.is_some(),
            "hold frames describe the hold"
        );
        let j: serde_json::Value =
            serde_json::from_slice(&json_request(&fs[0], false, 900)).unwrap();
        assert_eq!(j["rgb"]["width"], 64);
        assert_eq!(j["timeout_ms"], 900);
        assert!(j.get("depth").is_none());
        let fs = frames(1, (64, 48), 3, Encoding::Jpeg).unwrap();
        assert!(fs[0].rgb.starts_with(&[0xFF, 0xD8]) && fs[0].rgb.ends_with(&[0xFF, 0xD9]));
        assert_eq!(
            pb_request(&fs[0], false, 0).rgb.unwrap().width,
            0,
            "compressed frames carry no size"
        );
    }
}
