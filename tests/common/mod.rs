//! Shared helpers for the service tests: servers on 127.0.0.1:0 with a real or a
//! stand-in depth backend, simulator frames as requests, and a tiny HTTP client.
#![allow(dead_code)]

pub mod judge;

use ndarray::Array4;
use quaygrasp::api::pb;
use quaygrasp::config::ServeConfig;
use quaygrasp::depth::{DepthBackend, DepthError, ModelInfo, ModelInput, Provider};
use quaygrasp::server::Server;
use quaygrasp::sim::{self, Scenario, SceneSpec};
use std::io::{Read, Write};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Answers "everything lies on the reference plane" after `work`; counts runs.
pub struct PlaneBackend {
    pub info: ModelInfo,
    pub work: Duration,
    pub executions: Arc<AtomicU64>,
}

impl DepthBackend for PlaneBackend {
    fn info(&self) -> &ModelInfo {
        &self.info
    }
    fn run(&mut self, batch: &ModelInput) -> Result<Array4<f32>, DepthError> {
        self.executions.fetch_add(1, Ordering::SeqCst);
        std::thread::sleep(self.work);
        Ok(batch.plane_prior.clone())
    }
}

pub fn plane_info() -> ModelInfo {
    ModelInfo {
        name: "plane".into(),
        version: "test".into(),
        input_size: (320, 240),
        structure_prior: false,
        fixed_batch: None,
        requested_provider: Provider::Cpu,
        provider: Provider::Cpu,
        provider_note: None,
        model_path: "plane.onnx".into(),
        runtime_path: "none".into(),
    }
}

/// The service's engine over the committed depth model (no listeners), as
/// the acceptance tests that plan many frames use it.
pub fn model_engine() -> Arc<quaygrasp::service::Engine> {
    use quaygrasp::batcher::{BatchConfig, Batcher};
    use quaygrasp::service::{Engine, EngineConfig};
    let mut config = test_config();
    config.model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("model/quaydepth.onnx");
    let backends = quaygrasp::cli::serve::load_backends(&config)
        .expect("ONNX Runtime and the committed model");
    let model = backends[0].info().clone();
    let batcher = Batcher::start(
        BatchConfig {
            max_batch_size: 4,
            max_queue_delay: Duration::from_millis(2),
            max_queue_size: 64,
        },
        backends,
    );
    Arc::new(Engine::new(
        EngineConfig {
            max_timeout: Duration::from_secs(60),
            ..Default::default()
        },
        batcher,
        model,
    ))
}

pub fn test_config() -> ServeConfig {
    ServeConfig {
        http_addr: "127.0.0.1:0".parse().unwrap(),
        grpc_addr: "127.0.0.1:0".parse().unwrap(),
        drain_timeout_s: 5,
        ..Default::default()
    }
}

/// A server whose model is the stand-in plane backend taking `work` per batch.
pub async fn plane_server(mut config: ServeConfig, work: Duration) -> (Server, Arc<AtomicU64>) {
    config.http_addr = "127.0.0.1:0".parse().unwrap();
    config.grpc_addr = "127.0.0.1:0".parse().unwrap();
    let executions = Arc::new(AtomicU64::new(0));
    let backend = PlaneBackend {
        info: plane_info(),
        work,
        executions: Arc::clone(&executions),
    };
    let server = quaygrasp::server::start(&config, vec![Box::new(backend)], plane_info())
        .await
        .unwrap();
    wait_ready(server.http_addr).await;
    (server, executions)
}

/// A server with the committed ONNX model through ONNX Runtime.
pub async fn model_server(mut config: ServeConfig) -> Server {
    config.model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("model/quaydepth.onnx");
    config.intra_op_threads = 1;
    let backends = quaygrasp::cli::serve::load_backends(&config)
        .expect("ONNX Runtime and model/quaydepth.onnx (run scripts/fetch-onnxruntime.sh)");
    let info = backends[0].info().clone();
    let server = quaygrasp::server::start(&config, backends, info)
        .await
        .unwrap();
    wait_ready(server.http_addr).await;
    server
}

pub async fn wait_ready(addr: SocketAddr) {
    for _ in 0..600 {
        if http(addr, "GET", "/health/ready", "", b"").await.0 == 200 {
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("server never became ready");
}

/// The model version `GET /v1/model` reports.
pub async fn model_version(addr: SocketAddr) -> String {
    let (status, _, body) = http(addr, "GET", "/v1/model", "", b"").await;
    assert_eq!(status, 200);
    serde_json::from_slice::<serde_json::Value>(&body).unwrap()["version"]
        .as_str()
        .unwrap()
        .to_string()
}

/// `POST /v1/plan` with a JSON body; returns (status, headers, body).
pub async fn post_plan(addr: SocketAddr, json: &[u8]) -> (u16, String, Vec<u8>) {
    http(addr, "POST", "/v1/plan", "application/json", json).await
}

/// One HTTP/1.1 request with `Connection: close`; returns (status, headers, body).
pub async fn http(
    addr: SocketAddr,
    method: &str,
    path: &str,
    content_type: &str,
    body: &[u8],
) -> (u16, String, Vec<u8>) {
    let (method, path, content_type, body) = (
        method.to_string(),
        path.to_string(),
        content_type.to_string(),
        body.to_vec(),
    );
    tokio::task::spawn_blocking(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n", body.len());
        if !content_type.is_empty() {
            head += &format!("Content-Type: {content_type}\r\n");
        }
        head += "\r\n";
        s.write_all(head.as_bytes()).unwrap();
        s.write_all(&body).unwrap();
        let mut raw = Vec::new();
        let _ = s.read_to_end(&mut raw);
        let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a response head");
        let head = String::from_utf8_lossy(&raw[..split]).to_string();
        let status: u16 = head.split_whitespace().nth(1).unwrap().parse().unwrap();
        let mut body = raw[split + 4..].to_vec();
        if head.to_ascii_lowercase().contains("transfer-encoding: chunked") {
            body = dechunk(&body);
        }
        (status, head, body)
    })
    .await
    .unwrap()
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(eol) = b.windows(2).position(|w| w == b"\r\n") {
        let n =
            usize::from_str_radix(std::str::from_utf8(&b[..eol]).unwrap().trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.extend_from_slice(&b[eol + 2..eol + 2 + n]);
        b = &b[eol + 2 + n + 2..];
    }
    out
}

/// A simulated frame and its files' bytes.
pub struct SimFrame {
    pub frame: sim::Frame,
    pub jpeg: Vec<u8>,
    pub png: Vec<u8>,
    pub sensor_png: Vec<u8>,
}

pub fn sim_frame(scenario: Scenario, seed: u64, index: u64) -> SimFrame {
    let frame = sim::simulate(
        scenario,
        seed,
        index,
        320,
        240,
        &SceneSpec {
            sensor: true,
            ..Default::default()
        },
    );
    let im = &frame.images;
    let rgb = image::RgbImage::from_raw(im.width, im.height, im.rgb.clone()).unwrap();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
        .encode_image(&rgb)
        .unwrap();
    let mut png = Vec::new();
    rgb.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mm = sim::depth_to_mm(im.sensor_depth.as_ref().unwrap());
    let g = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(im.width, im.height, mm).unwrap();
    let mut sensor_png = Vec::new();
    g.write_to(
        &mut std::io::Cursor::new(&mut sensor_png),
        image::ImageFormat::Png,
    )
    .unwrap();
    SimFrame {
        frame,
        jpeg,
        png,
        sensor_png,
    }
}

pub fn pb_camera(scene: &sim::Scene) -> pb::Camera {
    let c = &scene.camera;
    pb::Camera {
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
    }
}

pub fn pb_request(f: &SimFrame, frame_id: &str, with_depth: bool) -> pb::PlanRequest {
    let g = &f.frame.scene.gripper;
    pb::PlanRequest {
        frame_id: frame_id.into(),
        rgb: Some(pb::Image {
            encoding: "jpeg".into(),
            data: f.jpeg.clone().into(),
            ..Default::default()
        }),
        depth: with_depth.then(|| pb::Image {
            encoding: "png16_mm".into(),
            data: f.sensor_png.clone().into(),
            ..Default::default()
        }),
        camera: Some(pb_camera(&f.frame.scene)),
        gripper: Some(pb::Gripper {
            max_opening: g.max_opening,
            jaw_width: g.jaw_width,
            finger_depth: g.finger_depth,
            jaw_thickness: 0.0,
            // The tool, as a crane controller names and rates it.
            kind: g.kind.clone(),
            capacity_m3: g.capacity_m3,
        }),
        // The hold, as the controller knows it (a grab's bites need it).
        workspace: f.frame.scene.structure.as_ref().map(|h| pb::Workspace {
            hold_min: h.hold.min.to_vec(),
            hold_max: h.hold.max.to_vec(),
            hatch_min: h.hatch.min.to_vec(),
            hatch_max: h.hatch.max.to_vec(),
            hatch_z: h.hatch.z,
        }),
        max_grasps: 5,
        floor_z: Some(0.0),
        ..Default::default()
    }
}

/// The contract's JSON plan request for a frame.
pub fn json_request(f: &SimFrame, frame_id: &str, with_depth: bool) -> serde_json::Value {
    use base64::Engine as _;
    let b64 = |b: &[u8]| base64::engine::general_purpose::STANDARD.encode(b);
    let s = &f.frame.scene;
    let c = &s.camera;
    let mut v = serde_json::json!({
        "frame_id": frame_id,
        "rgb": {"encoding": "jpeg", "data": b64(&f.jpeg)},
        "camera": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                   "camera_to_world": {"rotation": c.camera_to_world.rotation, "translation": c.camera_to_world.translation}},
        "gripper": {"max_opening": s.gripper.max_opening, "jaw_width": s.gripper.jaw_width, "finger_depth": s.gripper.finger_depth},
        "max_grasps": 5
    });
    if with_depth {
        v["depth"] = serde_json::json!({"encoding": "png16_mm", "data": b64(&f.sensor_png)});
    }
    v
}

pub async fn grpc_client(
    addr: SocketAddr,
) -> pb::grasp_planner_client::GraspPlannerClient<tonic::transport::Channel> {
    pb::grasp_planner_client::GraspPlannerClient::connect(format!("http://{addr}"))
        .await
        .unwrap()
        .max_decoding_message_size(64 << 20)
        .max_encoding_message_size(64 << 20)
}
