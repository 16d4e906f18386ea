//! Writes the README's example requests from one simulated hold frame:
//! `plan_request.json` (HTTP, CONTRACT.md's JSON) and `plan_request.grpc.json`
//! (the protobuf JSON mapping grpcurl takes), and for multipart requests the
//! frame's files `frame.jpg` and `depth.png` with `plan_request.multipart.json`
//! (the same request without image data).
//!
//! cargo run --release --example plan_requests -- examples

use base64::Engine as _;
use quaygrasp::sim::{self, Scenario, SceneSpec};
use serde_json::json;

fn main() -> anyhow::Result<()> {
    let dir =
        std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "examples".into()));
    let spec = SceneSpec {
        sensor: true,
        groups: Some(3),
        bulk: Some(false),
        ..Default::default()
    };
    let frame = sim::simulate(Scenario::Hold, 7, 3, 320, 240, &spec);
    let im = &frame.images;
    let rgb = image::RgbImage::from_raw(im.width, im.height, im.rgb.clone()).expect("size");
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85).encode_image(&rgb)?;
    let mm = sim::depth_to_mm(im.sensor_depth.as_ref().expect("sensor"));
    let depth =
        image::ImageBuffer::<image::Luma<u16>, _>::from_raw(im.width, im.height, mm).expect("size");
    let mut png = Vec::new();
    depth.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let s = &frame.scene;
    let c = &s.camera;
    let st = s.structure.as_ref().expect("hold");
    let g = &s.gripper;
    let http = json!({
        "frame_id": "crane3-000123",
        "rgb": {"encoding": "jpeg", "data": b64(&jpeg)},
        "depth": {"encoding": "png16_mm", "data": b64(&png)},
        "camera": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                   "camera_to_world": {"rotation": c.camera_to_world.rotation, "translation": c.camera_to_world.translation}},
        "gripper": {"max_opening": g.max_opening, "jaw_width": g.jaw_width, "finger_depth": g.finger_depth, "kind": g.kind},
        "workspace": {"hold_min": st.hold.min, "hold_max": st.hold.max, "hatch_min": st.hatch.min, "hatch_max": st.hatch.max, "hatch_z": st.hatch.z},
        "max_grasps": 3
    });
    let mut grpc = http.clone();
    grpc["camera"]["camera_to_world"]["rotation"] = json!(c
        .camera_to_world
        .rotation
        .iter()
        .flatten()
        .collect::<Vec<_>>());
    grpc["maxGrasps"] = grpc["max_grasps"].take();
    grpc.as_object_mut().expect("object").remove("max_grasps");
    std::fs::write(
        dir.join("plan_request.json"),
        serde_json::to_string_pretty(&http)? + "\n",
    )?;
    std::fs::write(
        dir.join("plan_request.grpc.json"),
        serde_json::to_string_pretty(&grpc)? + "\n",
    )?;
    let mut multipart = http.clone();
    let fields = multipart.as_object_mut().expect("object");
    fields.remove("rgb");
    fields.remove("depth");
    std::fs::write(
        dir.join("plan_request.multipart.json"),
        serde_json::to_string_pretty(&multipart)? + "\n",
    )?;
    std::fs::write(dir.join("frame.jpg"), &jpeg)?;
    std::fs::write(dir.join("depth.png"), &png)?;
    println!(
        "wrote {}/plan_request.json, plan_request.grpc.json, plan_request.multipart.json, frame.jpg, depth.png",
        dir.display()
    );
    Ok(())
}
