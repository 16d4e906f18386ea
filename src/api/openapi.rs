//! The OpenAPI 3 description of the HTTP API, built from the same names the
//! handlers use; tests check that it lists every route the router serves.

use crate::grasp::GripperKind;
use serde_json::{json, Value};

fn image_schema(encodings: &[&str]) -> Value {
    json!({
        "type": "object",
        "required": ["encoding"],
        "properties": {
            "encoding": {"type": "string", "enum": encodings},
            "data": {"type": "string", "format": "byte", "description": "Base64 (JSON requests); omitted when the multipart file part carries the bytes."},
            "width": {"type": "integer", "minimum": 0, "description": "Required for raw encodings."},
            "height": {"type": "integer", "minimum": 0},
            "stride": {"type": "integer", "minimum": 0, "description": "Bytes per row for raw encodings; 0 = packed."}
        }
    })
}

fn vec_n(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}

fn described(mut schema: Value, description: &str) -> Value {
    schema["description"] = json!(description);
    schema
}

fn error_response(description: &str) -> Value {
    json!({"description": description, "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}})
}

pub fn document() -> Value {
    json!({
        "openapi": "3.0.3",
        "info": {
            "title": "quaygrasp",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Grasp planning for ship unloaders and quayside cranes. Metres, radians, milliseconds; quaternions [x, y, z, w]; every pose in the crane (world) frame."
        },
        "paths": {
            "/v1/plan": {
                "post": {
                    "summary": "Plan grasps for one frame",
                    "requestBody": {
                        "required": true,
                        "content": {
                            "application/json": {"schema": {"$ref": "#/components/schemas/PlanRequest"}},
                            "multipart/form-data": {
                                "schema": {
                                    "type": "object",
                                    "required": ["request"],
                                    "properties": {
                                        "request": {"$ref": "#/components/schemas/PlanRequest"},
                                        "rgb": {"type": "string", "format": "binary"},
                                        "depth": {"type": "string", "format": "binary"}
                                    }
                                }
                            }
                        }
                    },
                    "responses": {
                        "200": {"description": "The plan", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Plan"}}}},
                        "400": error_response("Invalid request; error.field names the field"),
                        "413": {"description": "Body larger than the server's limit"},
                        "429": error_response("Queue full; see Retry-After"),
                        "503": error_response("Draining or not ready"),
                        "504": error_response("Deadline exceeded"),
                        "500": error_response("Model or backend failure")
                    }
                }
            },
            "/v1/model": {"get": {"summary": "The loaded model and limits", "responses": {"200": {"description": "Model information", "content": {"application/json": {"schema": {"type": "object"}}}}}}},
            "/health/live": {"get": {"summary": "Liveness: the process runs", "responses": {"200": {"description": "Live"}}}},
            "/health/ready": {"get": {"summary": "Readiness: warmed up, model healthy, not draining", "responses": {"200": {"description": "Ready"}, "503": {"description": "Not ready"}}}},
            "/metrics": {"get": {"summary": "Prometheus metrics", "responses": {"200": {"description": "Prometheus text format", "content": {"text/plain": {}}}}}},
            "/openapi.json": {"get": {"summary": "This document", "responses": {"200": {"description": "OpenAPI 3 document"}}}}
        },
        "components": {
            "schemas": {
                "PlanRequest": {
                    "type": "object",
                    "required": ["camera", "gripper"],
                    "properties": {
                        "frame_id": {"type": "string"},
                        "rgb": image_schema(&["jpeg", "png", "rgb8"]),
                        "depth": image_schema(&["png16_mm", "f32_m"]),
                        "camera": {
                            "type": "object",
                            "required": ["fx", "fy", "cx", "cy", "camera_to_world"],
                            "properties": {
                                "fx": {"type": "number", "exclusiveMinimum": 0}, "fy": {"type": "number", "exclusiveMinimum": 0},
                                "cx": {"type": "number"}, "cy": {"type": "number"},
                                "camera_to_world": {
                                    "type": "object",
                                    "required": ["rotation", "translation"],
                                    "properties": {
                                        "rotation": {"type": "array", "items": vec_n(3), "minItems": 3, "maxItems": 3, "description": "Row-major; p_w = R p_c + t"},
                                        "translation": vec_n(3)
                                    }
                                }
                            }
                        },
                        "gripper": {
                            "type": "object",
                            "required": ["max_opening", "jaw_width", "finger_depth"],
                            "properties": {
                                "max_opening": {"type": "number"}, "jaw_width": {"type": "number"},
                                "finger_depth": {"type": "number"}, "jaw_thickness": {"type": "number"},
                                "capacity_m3": described(json!({"type": "number", "exclusiveMinimum": 0}), "A grab's rated capacity, m³: bites expected to take less than half of it rank below those that fill it"),
                                "kind": {"type": "string", "enum": GripperKind::NAMES,
                                         "description": "clamshell_grab digs bulk only; two_jaw_grab, tongs and parallel_jaw pick unit loads only; unspecified (the default) lets the scene decide"}
                            }
                        },
                        "workspace": {
                            "type": "object",
                            "required": ["hold_min", "hold_max", "hatch_min", "hatch_max", "hatch_z"],
                            "properties": {"hold_min": vec_n(3), "hold_max": vec_n(3), "hatch_min": vec_n(2), "hatch_max": vec_n(2), "hatch_z": {"type": "number"}}
                        },
                        "floor_z": {"type": "number", "description": "Reference plane height (tank top or table); default workspace.hold_min[2] or 0"},
                        "max_grasps": {"type": "integer", "minimum": 0, "maximum": crate::service::request::MAX_GRASPS_LIMIT},
                        "timeout_ms": {"type": "integer", "minimum": 0, "description": "Capped by the server"},
                        "unit_height_m": {"type": "number", "exclusiveMinimum": 0, "maximum": crate::service::request::MAX_UNIT_HEIGHT_M,
                                          "description": "Height of one unit load of the cargo in view, from the stowage plan: with measured depth, a load taller than 1.5 units is a stack and the jaws grip within its top unit"}
                    }
                },
                "Grasp": {
                    "type": "object",
                    "properties": {
                        "rank": {"type": "integer"}, "kind": {"type": "string", "enum": ["pick", "dig"]},
                        "position": vec_n(3), "orientation": vec_n(4), "approach": vec_n(3), "closing_axis": vec_n(3),
                        "width": {"type": "number"}, "confidence": {"type": "number", "minimum": 0, "maximum": 1},
                        "object_id": {"type": "integer"}, "pixel": {"type": "array", "items": {"type": "integer"}},
                        "bite_volume_m3": described(json!({"type": "number"}), "Dig: estimated material in the bite, m³"),
                        "object_centre": described(vec_n(3), "Pick: estimated centre of the whole load (world, at its top); the jaws' centre (position) need not share it")
                    }
                },
                "Plan": {
                    "type": "object",
                    "properties": {
                        "frame_id": {"type": "string"},
                        "grasps": {"type": "array", "items": {"$ref": "#/components/schemas/Grasp"}},
                        "depth_source": {"type": "string", "enum": ["predicted", "sensor", "fused"]},
                        "model": {"type": "object", "properties": {"name": {"type": "string"}, "version": {"type": "string"}}},
                        "timings_ms": {"type": "object", "properties": {
                            "decode": {"type": "number"}, "queue": {"type": "number"}, "infer": {"type": "number"},
                            "reconstruct": {"type": "number"}, "plan": {"type": "number"}, "total": {"type": "number"}}},
                        "frame": {"type": "string", "enum": ["world"]},
                        "alignment": described(json!({"type": "object", "properties": {
                            "scale": {"type": "number"}, "shift": {"type": "number"}, "inlier_share": {"type": "number"},
                            "residual": described(json!({"type": "number"}), "Median |z_sensor − aligned prediction| / z_sensor where both exist"),
                            "filled_holes": described(json!({"type": "boolean"}), "False when the residual exceeded the fill limit: the sensor's holes stayed unknown and depth_source is sensor")}}),
                            "RGB + sensor requests: how the prediction was aligned to the sensor (z_sensor ≈ scale · z_predicted + shift)")
                    }
                },
                "Error": {
                    "type": "object",
                    "properties": {"error": {"type": "object", "properties": {
                        "code": {"type": "string"}, "message": {"type": "string"}, "field": {"type": "string", "nullable": true}}}}
                }
            }
        }
    })
}
