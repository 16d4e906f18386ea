"""Camera geometry shared with the Rust service: the plane prior and the reference plane."""
from __future__ import annotations

import numpy as np

W, H = 320, 240
DZ_CLAMP = -0.25  # prior = -1 / min(dz, -0.25) <= 4

PLANE_PRIOR_FORMULA = (
    "for pixel (u,v) (u=column, v=row, pixel centres at integers): d_c = ((u-cx)/fx, (v-cy)/fy, 1); "
    "dz = R[2][0]*d_c.x + R[2][1]*d_c.y + R[2][2] (R = camera_to_world rotation, row-major); "
    "plane_prior = -1/min(dz, -0.25); computed in float64, cast to float32. It is Z/h of the reference "
    "plane z = plane_z seen through the pixel, clamped to at most 4."
)

# The ONNX metadata value the service keys on: with it, a request that carries a workspace gets the
# structure prior; without it (older models), the plane prior.
STRUCTURE_PRIOR = (
    "structure: the `plane_prior` input is the empty hold when the workspace is known: Z/h of the first hit "
    "of each pixel's ray on the tank top, walls, deck and coaming built from the workspace (hold box, hatch "
    "opening, coaming top; no hopper slopes), by the simulator's ray caster (`quaygrasp prior`, "
    "src/depth/prior.rs), clamped at 4, the plane prior where the ray hits nothing; without a workspace, and on "
    "the bench, it is the plane prior. Trained with the plane prior on 20% of hold crops."
)


def plane_z(scene: dict) -> float:
    """Reference plane height: structure.floor_z for 'hold' (the tank top), table_z for 'bench'."""
    structure = scene.get("structure") or {}
    if scene.get("scenario") == "bench" or "floor_z" not in structure:
        for where in (scene, structure, scene.get("table") or {}):
            for key in ("table_z", "z"):
                if key == "z" and where is not scene.get("table"):
                    continue
                if key in where:
                    return float(where[key])
        raise KeyError("bench scene.json has no table_z")
    return float(structure["floor_z"])


def camera_height(scene: dict) -> float:
    """h = t.z - plane_z."""
    return float(scene["camera"]["camera_to_world"]["translation"][2]) - plane_z(scene)


def ray_dz(camera: dict, width: int = W, height: int = H) -> np.ndarray:
    """World z change per metre of optical-axis depth, per pixel [height, width] float64:
    a point at depth Z through the pixel lies at z = t.z + Z * dz."""
    fx, fy, cx, cy = (float(camera[k]) for k in ("fx", "fy", "cx", "cy"))
    r = np.asarray(camera["camera_to_world"]["rotation"], dtype=np.float64)
    u = np.arange(width, dtype=np.float64)[None, :]
    v = np.arange(height, dtype=np.float64)[:, None]
    dx = (u - cx) / fx
    dy = (v - cy) / fy
    return r[2][0] * dx + r[2][1] * dy + r[2][2]


def plane_prior(camera: dict, width: int = W, height: int = H) -> np.ndarray:
    """The plane prior [height, width] float32, exactly as the service computes it."""
    return (-1.0 / np.minimum(ray_dz(camera, width, height), DZ_CLAMP)).astype(np.float32)
