//! Back-projection of a depth image to world points.
//!
//! Each valid pixel becomes one point p_w = R·(Z·K⁻¹[u, v, 1]) + t. Pixels
//! sitting between the two sides of a depth jump ("flying pixels", which
//! real sensors and the simulator's both produce) are dropped: they float
//! in free space beside every object edge and would read as obstacles.

use super::DepthImage;
use crate::camera::CameraModel;

/// World points of one frame, structure of arrays (cache-friendly passes).
#[derive(Debug, Clone, Default)]
pub struct Cloud {
    /// World x, metres.
    pub x: Vec<f32>,
    /// World y, metres.
    pub y: Vec<f32>,
    /// World z, metres.
    pub z: Vec<f32>,
    /// Pixel index v·width + u the point came from.
    pub pixel: Vec<u32>,
    /// Whether the sensor measured this pixel (false: filled or predicted).
    pub measured: Vec<bool>,
    /// Pixels dropped as flying pixels.
    pub flying: usize,
    /// Back-projected points the caller's filter rejected (structure).
    pub rejected: usize,
    /// xy bounding box of the kept points: [x_lo, y_lo, x_hi, y_hi].
    pub bbox: [f32; 4],
}

impl Cloud {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Median of the usable depths in an image (0 when none), from a strided sample.
pub fn median_depth(depth: &[f32]) -> f64 {
    let step = (depth.len() / 4096).max(1);
    let mut s: Vec<f32> = depth
        .iter()
        .step_by(step)
        .copied()
        .filter(|&z| usable(z))
        .collect();
    if s.is_empty() {
        return 0.0;
    }
    let mid = s.len() / 2;
    let (_, m, _) = s.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *m as f64
}

/// Depth accepted as a measurement: finite, positive and below 10 km.
fn usable(z: f32) -> bool {
    z.is_finite() && z > 0.0 && z < 1e4
}

/// Whether depth `z` lies strictly between neighbours `a` and `b` with jumps
/// larger than `tau` to both: the signature of a mixed return at an edge.
#[inline]
fn between(z: f32, a: f32, b: f32, tau: f32) -> bool {
    let (da, db) = (z - a, z - b);
    // Opposite signs and both large; an invalid neighbour (0, NaN) never
    // qualifies because the product test fails or the depth is unusable.
    // The jump tests first: on smooth surfaces they fail at once (most pixels).
    da.abs() > tau && db.abs() > tau && (da > 0.0) != (db > 0.0) && usable(a) && usable(b)
}

/// Back-projects every usable pixel and keeps the world points `keep`
/// accepts (x, y, z). `camera` must describe the depth image's own
/// resolution; `sensor_valid`, when its length matches, marks measured pixels.
pub fn back_project(
    depth: &DepthImage,
    camera: &CameraModel,
    sensor_valid: Option<&[bool]>,
    keep: impl Fn(f32, f32, f32) -> bool,
) -> Cloud {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let d = &depth.data;
    let mut cloud = Cloud {
        bbox: [f32::MAX, f32::MAX, f32::MIN, f32::MIN],
        ..Default::default()
    };
    if w == 0 || h == 0 || d.len() != w * h {
        return cloud;
    }
    let valid = sensor_valid.filter(|v| v.len() == w * h);
    let r = camera.camera_to_world.rotation;
    let t = camera.camera_to_world.translation;
    let (fx, fy, cx, cy) = (camera.fx, camera.fy, camera.cx, camera.cy);
    // Reserve for every pixel: one allocation, no counting pass.
    let n_valid = d.len();
    for v in [&mut cloud.x, &mut cloud.y, &mut cloud.z] {
        v.reserve(n_valid);
    }
    cloud.pixel.reserve(n_valid);
    cloud.measured.reserve(n_valid);
    // A jump of 1.2 % of the range is > 4σ of a good sensor and far above
    // what a surface seen at less than ~70° incidence gives between pixels.
    const FLYING_REL: f32 = 0.012;
    // World ray of (u, v) = R·[xn, yn, 1]: a per-column term plus a per-row
    // term, tabulated once. f32 keeps micrometres at 100 m.
    let col: Vec<[f32; 3]> = (0..w)
        .map(|u| {
            let xn = (u as f64 - cx) / fx;
            [
                (r[0][0] * xn) as f32,
                (r[1][0] * xn) as f32,
                (r[2][0] * xn) as f32,
            ]
        })
        .collect();
    let t32 = [t[0] as f32, t[1] as f32, t[2] as f32];
    for vi in 0..h {
        let yn = (vi as f64 - cy) / fy;
        let row = [
            (r[0][1] * yn + r[0][2]) as f32,
            (r[1][1] * yn + r[1][2]) as f32,
            (r[2][1] * yn + r[2][2]) as f32,
        ];
        let line = vi * w;
        for (ui, c) in col.iter().enumerate() {
            let k = line + ui;
            let z = d[k];
            if !usable(z) {
                continue;
            }
            let tau = FLYING_REL * z;
            // Every test below needs a jump to a direct neighbour; most pixels
            // lie on smooth surfaces and have none.
            let near = |a: f32| (z - a).abs() <= tau;
            let smooth = (ui == 0 || ui + 1 >= w || (near(d[k - 1]) && near(d[k + 1])))
                && (vi == 0 || vi + 1 >= h || (near(d[k - w]) && near(d[k + w])));
            // A jump may span two pixels (both mixed, or one lost): the pixel
            // is also flying between a neighbour and the pixel beyond the other.
            let flying = !smooth
                && ((ui > 0
                    && ui + 1 < w
                    && (between(z, d[k - 1], d[k + 1], tau)
                        || (ui + 2 < w && between(z, d[k - 1], d[k + 2], tau))
                        || (ui > 1 && between(z, d[k - 2], d[k + 1], tau))))
                    || (vi > 0
                        && vi + 1 < h
                        && (between(z, d[k - w], d[k + w], tau)
                            || (vi + 2 < h && between(z, d[k - w], d[k + 2 * w], tau))
                            || (vi > 1 && between(z, d[k - 2 * w], d[k + w], tau)))));
            if flying {
                cloud.flying += 1;
                continue;
            }
            let p = [
                t32[0] + z * (c[0] + row[0]),
                t32[1] + z * (c[1] + row[1]),
                t32[2] + z * (c[2] + row[2]),
            ];
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                continue;
            }
            if !keep(p[0], p[1], p[2]) {
                cloud.rejected += 1;
                continue;
            }
            let b = &mut cloud.bbox;
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
            cloud.x.push(p[0]);
            cloud.y.push(p[1]);
            cloud.z.push(p[2]);
            cloud.pixel.push(k as u32);
            cloud.measured.push(valid.is_none_or(|m| m[k]));
        }
    }
    cloud
}
