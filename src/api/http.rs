//! HTTP (axum): `POST /v1/plan` (JSON with base64 images, or multipart with image
//! files), `GET /v1/model`, `/health/live`, `/health/ready`, `/metrics`, `/openapi.json`.

use crate::error::ServiceError;
use crate::frame::EncodedImage;
use crate::grasp::{GripperSpec, Workspace};
use crate::service::{Engine, RawCamera, RawPlanRequest};
use crate::telemetry;
use axum::extract::{FromRequest, Multipart, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use base64::Engine as _;
use serde::Deserialize;
use std::sync::Arc;
use std::time::Duration;
use tokio::time::Instant;

#[derive(Debug, Deserialize, Default)]
pub struct JsonImage {
    #[serde(default)]
    pub encoding: String,
    /// Base64; absent in multipart requests, where the file part carries the bytes.
    #[serde(default)]
    pub data: Option<String>,
    #[serde(default)]
    pub width: u32,
    #[serde(default)]
    pub height: u32,
    #[serde(default)]
    pub stride: u32,
}

#[derive(Debug, Deserialize)]
pub struct JsonTransform {
    pub rotation: Vec<Vec<f64>>,
    pub translation: Vec<f64>,
}

#[derive(Debug, Deserialize)]
pub struct JsonCamera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub camera_to_world: JsonTransform,
}

/// The JSON plan request (CONTRACT.md "The plan request").
#[derive(Debug, Deserialize, Default)]
pub struct JsonPlanRequest {
    #[serde(default)]
    pub frame_id: String,
    pub rgb: Option<JsonImage>,
    pub depth: Option<JsonImage>,
    pub camera: Option<JsonCamera>,
    pub gripper: Option<GripperSpec>,
    pub workspace: Option<Workspace>,
    pub floor_z: Option<f64>,
    pub max_grasps: Option<u32>,
    pub timeout_ms: Option<u64>,
    /// Height of one unit load, from the stowage plan (optional).
    pub unit_height_m: Option<f64>,
}

fn decode_b64(
    field: &str,
    image: JsonImage,
    file: Option<Vec<u8>>,
) -> Result<EncodedImage, ServiceError> {
    let data = match (file, image.data) {
        (Some(bytes), _) => bytes,
        (None, Some(b64)) => base64::engine::general_purpose::STANDARD
            .decode(b64.trim())
            .map_err(|e| {
                ServiceError::invalid(format!("{field}.data"), format!("is not valid base64: {e}"))
            })?,
        (None, None) => {
            return Err(ServiceError::invalid(
                format!("{field}.data"),
                "is required",
            ))
        }
    };
    Ok(EncodedImage {
        encoding: image.encoding,
        data,
        width: image.width,
        height: image.height,
        stride: image.stride,
    })
}

/// Converts the JSON request, with file parts from multipart taking the place of base64.
pub fn raw_request(
    req: JsonPlanRequest,
    rgb_file: Option<Vec<u8>>,
    depth_file: Option<Vec<u8>>,
) -> Result<(RawPlanRequest, Option<Duration>), ServiceError> {
    let rgb = match (req.rgb, rgb_file) {
        (Some(i), f) => Some(decode_b64("rgb", i, f)?),
        (None, Some(f)) => Some(EncodedImage {
            encoding: sniff(&f).into(),
            data: f,
            ..Default::default()
        }),
        (None, None) => None,
    };
    let depth = match (req.depth, depth_file) {
        (Some(i), f) => Some(decode_b64("depth", i, f)?),
        (None, Some(f)) => Some(EncodedImage {
            encoding: "png16_mm".into(),
            data: f,
            ..Default::default()
        }),
        (None, None) => None,
    };
    let camera = match req.camera {
        Some(c) => {
            let rows = &c.camera_to_world.rotation;
            if rows.len() != 3 || rows.iter().any(|r| r.len() != 3) {
                return Err(ServiceError::invalid(
                    "camera.camera_to_world.rotation",
                    "must be 3 rows of 3 values",
                ));
            }
            Some(RawCamera {
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                rotation: rows.iter().flatten().copied().collect(),
                translation: c.camera_to_world.translation,
            })
        }
        None => None,
    };
    Ok((
        RawPlanRequest {
            frame_id: req.frame_id,
            rgb,
            depth,
            camera,
            gripper: req.gripper,
            workspace: req.workspace,
            floor_z: req.floor_z,
            max_grasps: req.max_grasps,
            unit_height_m: req.unit_height_m,
        },
        req.timeout_ms.map(Duration::from_millis),
    ))
}

/// Names the encoding of an uploaded file from its first bytes.
fn sniff(data: &[u8]) -> &'static str {
    if data.starts_with(&[0xFF, 0xD8]) {
        "jpeg"
    } else if data.starts_with(b"\x89PNG") {
        "png"
    } else {
        "unknown"
    }
}

fn parse_json(bytes: &[u8]) -> Result<JsonPlanRequest, ServiceError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." || path.is_empty() {
            "body".to_string()
        } else {
            path
        };
        ServiceError::invalid(field, e.into_inner().to_string())
    })
}

async fn read_plan_request(
    request: Request,
) -> Result<(RawPlanRequest, Option<Duration>), ServiceError> {
    let content_type = request
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    if content_type.starts_with("multipart/form-data") {
        let mut mp = Multipart::from_request(request, &())
            .await
            .map_err(|e| ServiceError::invalid("body", e.body_text()))?;
        let (mut json, mut rgb, mut depth) = (None, None, None);
        while let Some(field) = mp
            .next_field()
            .await
            .map_err(|e| ServiceError::invalid("body", e.body_text()))?
        {
            let name = field.name().unwrap_or("").to_string();
            let bytes = field
                .bytes()
                .await
                .map_err(|e| ServiceError::invalid(name.clone(), e.body_text()))?
                .to_vec();
            match name.as_str() {
                "request" => json = Some(bytes),
                "rgb" => rgb = Some(bytes),
                "depth" => depth = Some(bytes),
                other => {
                    return Err(ServiceError::invalid(
                        other,
                        "unknown part (expected request, rgb, depth)",
                    ))
                }
            }
        }
        let req = match json {
            Some(b) => parse_json(&b)?,
            None => {
                return Err(ServiceError::invalid(
                    "request",
                    "the multipart body needs a JSON part named request",
                ))
            }
        };
        raw_request(req, rgb, depth)
    } else {
        let bytes = axum::body::to_bytes(request.into_body(), usize::MAX)
            .await
            .map_err(|_| {
                ServiceError::invalid(
                    "body",
                    "the body exceeds the size limit or could not be read",
                )
            })?;
        if bytes.is_empty() {
            return Err(ServiceError::invalid("body", "is empty"));
        }
        raw_request(parse_json(&bytes)?, None, None)
    }
}

async fn plan(State(engine): State<Arc<Engine>>, request: Request) -> Response {
    let start = Instant::now();
    let result = async {
        let (raw, timeout) = read_plan_request(request).await?;
        let deadline = engine.deadline(start, timeout);
        engine.plan(raw, deadline).await
    }
    .await;
    let response = match result {
        Ok(plan) => (StatusCode::OK, Json(plan)).into_response(),
        Err(e) => {
            telemetry::rejected(e.reason());
            tracing::debug!(error = %e, "http plan failed");
            e.into_response()
        }
    };
    telemetry::request("http", response.status().as_str(), start.elapsed());
    response
}

async fn model(State(engine): State<Arc<Engine>>) -> Response {
    let m = engine.model();
    let b = engine.batcher().config();
    Json(serde_json::json!({
        "name": m.name,
        "version": m.version,
        "input_size": [m.input_size.0, m.input_size.1],
        "execution_provider": format!("{:?}", m.provider).to_lowercase(),
        "batching": b,
        "limits": {
            "default_timeout_ms": engine.config.default_timeout.as_millis() as u64,
            "max_timeout_ms": engine.config.max_timeout.as_millis() as u64,
            "max_pixels": engine.config.decode_limits.max_pixels,
        },
    }))
    .into_response()
}

async fn ready(State(engine): State<Arc<Engine>>) -> Response {
    if engine.ready() {
        (StatusCode::OK, "ready\n").into_response()
    } else {
        let why = if engine.draining() {
            "draining\n"
        } else {
            "not ready\n"
        };
        (StatusCode::SERVICE_UNAVAILABLE, why).into_response()
    }
}

async fn metrics_text() -> Response {
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        telemetry::prometheus().render(),
    )
        .into_response()
}

pub fn router(engine: Arc<Engine>, max_body_bytes: usize) -> Router {
    Router::new()
        .route("/v1/plan", post(plan))
        .route("/v1/model", get(model))
        .route("/health/live", get(|| async { "live\n" }))
        .route("/health/ready", get(ready))
        .route("/metrics", get(metrics_text))
        .route(
            "/openapi.json",
            get(|| async { Json(super::openapi::document()) }),
        )
        .with_state(engine)
        // The whole body is bounded, not only what extractors read.
        .layer(axum::extract::DefaultBodyLimit::disable())
        .layer(tower_http::limit::RequestBodyLimitLayer::new(
            max_body_bytes,
        ))
}
