//! `quaygrasp.v1.GraspPlanner` over tonic: unary `Plan`, bidirectional
//! `PlanStream` (pipelined, answered in order) and `ModelInfo`.

use super::pb;
use crate::error::ServiceError;
use crate::frame::EncodedImage;
use crate::grasp::{GripperKind, GripperSpec, Workspace};
use crate::service::{Engine, PlanResponse, RawCamera, RawPlanRequest};
use crate::telemetry;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::Instant;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

/// Frames of one stream being planned at once; more wait for their turn.
const STREAM_PIPELINE: usize = 8;

pub struct GrpcApi {
    pub engine: Arc<Engine>,
}

/// Parses the `grpc-timeout` header ("100m", "2S", …): tonic turns an expired
/// one into CANCELLED, so the engine enforces it and answers DEADLINE_EXCEEDED.
pub fn grpc_timeout(metadata: &tonic::metadata::MetadataMap) -> Option<Duration> {
    transport_timeout(metadata).map(|t| t.saturating_sub(DEADLINE_MARGIN.min(t / 10)))
}

/// The server answers this much before the client's own timer would fire, so the
/// client reads DEADLINE_EXCEEDED rather than its local CANCELLED.
const DEADLINE_MARGIN: Duration = Duration::from_millis(10);

fn transport_timeout(metadata: &tonic::metadata::MetadataMap) -> Option<Duration> {
    let v = metadata.get("grpc-timeout")?.to_str().ok()?;
    let (num, unit) = v.split_at(v.len().checked_sub(1)?);
    let n: u64 = num.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n * 3600),
        "M" => Duration::from_secs(n * 60),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

fn image(i: pb::Image) -> EncodedImage {
    EncodedImage {
        encoding: i.encoding,
        data: i.data.to_vec(),
        width: i.width,
        height: i.height,
        stride: i.stride,
    }
}

fn fixed<const N: usize>(field: &str, v: &[f64]) -> Result<[f64; N], ServiceError> {
    v.try_into()
        .map_err(|_| ServiceError::invalid(field, format!("needs {N} values, got {}", v.len())))
}

/// Converts the protobuf request; a missing message is left for validation to name.
pub fn raw_request(
    req: pb::PlanRequest,
) -> Result<(RawPlanRequest, Option<Duration>), ServiceError> {
    let camera = req.camera.map(|c| {
        let t = c.camera_to_world.unwrap_or_default();
        RawCamera {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            rotation: t.rotation,
            translation: t.translation,
        }
    });
    let workspace = match req.workspace {
        Some(w) => Some(Workspace {
            hold_min: fixed("workspace.hold_min", &w.hold_min)?,
            hold_max: fixed("workspace.hold_max", &w.hold_max)?,
            hatch_min: fixed("workspace.hatch_min", &w.hatch_min)?,
            hatch_max: fixed("workspace.hatch_max", &w.hatch_max)?,
            hatch_z: w.hatch_z,
        }),
        None => None,
    };
    let gripper = match req.gripper {
        Some(g) => Some(GripperSpec {
            max_opening: g.max_opening,
            jaw_width: g.jaw_width,
            finger_depth: g.finger_depth,
            jaw_thickness: if g.jaw_thickness > 0.0 {
                g.jaw_thickness
            } else {
                GripperSpec::DEFAULT_THICKNESS_RATIO * g.jaw_width
            },
            kind: GripperKind::parse(&g.kind).ok_or_else(|| {
                ServiceError::invalid(
                    "gripper.kind",
                    format!(
                        "unknown kind {:?}; expected one of {}",
                        g.kind,
                        GripperKind::NAMES.join(", ")
                    ),
                )
            })?,
            capacity_m3: g.capacity_m3,
        }),
        None => None,
    };
    let timeout = (req.timeout_ms > 0).then(|| Duration::from_millis(req.timeout_ms as u64));
    Ok((
        RawPlanRequest {
            frame_id: req.frame_id,
            rgb: req.rgb.map(image),
            depth: req.depth.map(image),
            camera,
            gripper,
            workspace,
            floor_z: req.floor_z,
            max_grasps: Some(req.max_grasps),
            unit_height_m: req.unit_height_m,
        },
        timeout,
    ))
}

pub fn response(p: PlanResponse) -> pb::PlanResponse {
    pb::PlanResponse {
        frame_id: p.frame_id,
        grasps: p
            .grasps
            .into_iter()
            .map(|g| pb::Grasp {
                rank: g.rank,
                kind: match g.kind {
                    crate::grasp::GraspKind::Pick => "pick".into(),
                    crate::grasp::GraspKind::Dig => "dig".into(),
                },
                position: g.position.to_vec(),
                orientation: g.orientation.to_vec(),
                approach: g.approach.to_vec(),
                closing_axis: g.closing_axis.to_vec(),
                width: g.width,
                confidence: g.confidence,
                object_id: g.object_id,
                pixel: g.pixel.to_vec(),
                bite_volume_m3: g.bite_volume_m3,
                object_centre: g.object_centre.map(|c| c.to_vec()).unwrap_or_default(),
            })
            .collect(),
        depth_source: p.depth_source.as_str().into(),
        model: Some(pb::ModelVersion {
            name: p.model.name,
            version: p.model.version,
        }),
        timings_ms: Some(pb::Timings {
            decode: p.timings_ms.decode,
            queue: p.timings_ms.queue,
            infer: p.timings_ms.infer,
            reconstruct: p.timings_ms.reconstruct,
            plan: p.timings_ms.plan,
            total: p.timings_ms.total,
        }),
        frame: p.frame.into(),
        alignment: p.alignment.map(|a| pb::Alignment {
            scale: a.scale,
            shift: a.shift,
            inlier_share: a.inlier_share,
            residual: a.residual,
            filled_holes: a.filled_holes,
        }),
    }
}

/// Plans one protobuf request with the transport's timeout, recording metrics.
async fn plan_one(
    engine: &Arc<Engine>,
    req: pb::PlanRequest,
    transport_timeout: Option<Duration>,
) -> Result<pb::PlanResponse, Status> {
    let start = Instant::now();
    let result = async {
        let (raw, own_timeout) = raw_request(req)?;
        let requested = match (own_timeout, transport_timeout) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let deadline = engine.deadline(start, requested);
        engine.plan(raw, deadline).await
    }
    .await;
    let code = match &result {
        Ok(_) => tonic::Code::Ok,
        Err(e) => e.grpc_code(),
    };
    if let Err(e) = &result {
        telemetry::rejected(e.reason());
        tracing::debug!(error = %e, "grpc plan failed");
    }
    telemetry::request("grpc", &format!("{code:?}"), start.elapsed());
    result.map(response).map_err(|e| e.to_status())
}

#[tonic::async_trait]
impl pb::grasp_planner_server::GraspPlanner for GrpcApi {
    async fn plan(
        &self,
        request: Request<pb::PlanRequest>,
    ) -> Result<Response<pb::PlanResponse>, Status> {
        let timeout = grpc_timeout(request.metadata());
        plan_one(&self.engine, request.into_inner(), timeout)
            .await
            .map(Response::new)
    }

    type PlanStreamStream = ReceiverStream<Result<pb::PlanResponse, Status>>;

    async fn plan_stream(
        &self,
        request: Request<Streaming<pb::PlanRequest>>,
    ) -> Result<Response<Self::PlanStreamStream>, Status> {
        let timeout = grpc_timeout(request.metadata());
        let mut inbound = request.into_inner();
        let engine = Arc::clone(&self.engine);
        let (pending_tx, mut pending_rx) = mpsc::channel::<
            tokio::task::JoinHandle<Result<pb::PlanResponse, Status>>,
        >(STREAM_PIPELINE);
        let (out_tx, out_rx) = mpsc::channel(STREAM_PIPELINE);
        // Reader: starts each frame as it arrives, so frames overlap in the batcher.
        let reader_out = out_tx.clone();
        tokio::spawn(async move {
            loop {
                match inbound.message().await {
                    Ok(Some(req)) => {
                        let engine = Arc::clone(&engine);
                        let job =
                            tokio::spawn(async move { plan_one(&engine, req, timeout).await });
                        if pending_tx.send(job).await.is_err() {
                            break;
                        }
                    }
                    Ok(None) => break,
                    Err(status) => {
                        let _ = reader_out.send(Err(status)).await;
                        break;
                    }
                }
            }
        });
        // Writer: answers in request order; a failed frame ends the stream with its status.
        tokio::spawn(async move {
            while let Some(job) = pending_rx.recv().await {
                let item = job
                    .await
                    .unwrap_or_else(|e| Err(Status::internal(format!("plan task failed: {e}"))));
                let failed = item.is_err();
                if out_tx.send(item).await.is_err() || failed {
                    break;
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(out_rx)))
    }

    async fn model_info(
        &self,
        _: Request<pb::ModelInfoRequest>,
    ) -> Result<Response<pb::ModelInfoResponse>, Status> {
        let m = self.engine.model();
        let b = self.engine.batcher().config();
        Ok(Response::new(pb::ModelInfoResponse {
            model: Some(pb::ModelVersion {
                name: m.name.clone(),
                version: m.version.clone(),
            }),
            input_width: m.input_size.0,
            input_height: m.input_size.1,
            execution_provider: format!("{:?}", m.provider).to_lowercase(),
            max_batch_size: b.max_batch_size as u32,
            max_queue_size: b.max_queue_size as u32,
            max_queue_delay_ms: b.max_queue_delay.as_millis() as u32,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_grpc_timeouts() {
        let mut m = tonic::metadata::MetadataMap::new();
        assert_eq!(grpc_timeout(&m), None);
        m.insert("grpc-timeout", "250m".parse().unwrap());
        assert_eq!(
            grpc_timeout(&m),
            Some(Duration::from_millis(240)),
            "answers 10 ms early"
        );
        m.insert("grpc-timeout", "3S".parse().unwrap());
        assert_eq!(transport_timeout(&m), Some(Duration::from_secs(3)));
        m.insert("grpc-timeout", "50m".parse().unwrap());
        assert_eq!(
            grpc_timeout(&m),
            Some(Duration::from_millis(45)),
            "short deadlines lose a tenth"
        );
        m.insert("grpc-timeout", "x".parse().unwrap());
        assert_eq!(grpc_timeout(&m), None);
    }
}
