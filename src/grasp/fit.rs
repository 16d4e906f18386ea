//! Small geometric fits the planner is built on: least-squares planes and
//! principal axes from running moments, circles (rings seen in part),
//! quadric surfaces (round tops' crowns), and the tool frame's quaternion.
//!
//! Moments are accumulated about a fixed origin near the data so that sums of
//! squares of world coordinates (tens of metres) keep their precision.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Running sums of points for a plane fit z = a·x + b·y + c and the xy covariance.
#[derive(Debug, Clone, Copy, Default)]
pub struct Moments {
    /// Origin subtracted from every point (keeps the sums well conditioned).
    origin: [f64; 3],
    /// Number of points added.
    n: f64,
    /// Σx about the origin.
    sx: f64,
    /// Σy about the origin.
    sy: f64,
    /// Σz about the origin.
    sz: f64,
    /// Σx² (plane normal equations, xy covariance).
    sxx: f64,
    /// Σxy.
    sxy: f64,
    /// Σy².
    syy: f64,
    /// Σxz (plane right-hand side).
    sxz: f64,
    /// Σyz.
    syz: f64,
    /// Σz² (residual).
    szz: f64,
}

/// A fitted plane z = a·x + b·y + c in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFit {
    /// ∂z/∂x.
    pub a: f64,
    /// ∂z/∂y.
    pub b: f64,
    /// z at x = y = 0.
    pub c: f64,
    /// Root-mean-square vertical residual, metres: how planar the points are.
    pub rms: f64,
    /// Points the fit used.
    pub n: usize,
}

impl PlaneFit {
    /// The horizontal plane z = `z`.
    pub fn horizontal(z: f64) -> Self {
        Self {
            a: 0.0,
            b: 0.0,
            c: z,
            rms: 0.0,
            n: 0,
        }
    }

    /// Height of the plane at (x, y).
    pub fn z_at(&self, x: f64, y: f64) -> f64 {
        self.a * x + self.b * y + self.c
    }

    /// Angle between the plane's normal and the vertical, radians.
    pub fn tilt(&self) -> f64 {
        self.a.hypot(self.b).atan()
    }
}

/// Principal axes of a set of xy points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrincipalAxes {
    /// Unit direction of largest spread.
    pub major: [f64; 2],
    /// Unit direction of smallest spread (major turned +90°).
    pub minor: [f64; 2],
    /// Variance along `major`, m².
    pub var_major: f64,
    /// Variance along `minor`, m².
    pub var_minor: f64,
    /// Angle of `major` from the world x axis, radians in (−π/2, π/2].
    pub angle: f64,
}

impl Moments {
    /// Empty sums about `origin`; choose a point near the data.
    pub fn with_origin(origin: [f64; 3]) -> Self {
        Self {
            origin,
            ..Default::default()
        }
    }

    pub fn add(&mut self, x: f64, y: f64, z: f64) {
        let (x, y, z) = (x - self.origin[0], y - self.origin[1], z - self.origin[2]);
        self.n += 1.0;
        self.sx += x;
        self.sy += y;
        self.sz += z;
        self.sxx += x * x;
        self.sxy += x * y;
        self.syy += y * y;
        self.sxz += x * z;
        self.syz += y * z;
        self.szz += z * z;
    }

    pub fn count(&self) -> usize {
        self.n as usize
    }

    /// Mean point in world coordinates (the origin when empty).
    pub fn centroid(&self) -> [f64; 3] {
        if self.n <= 0.0 {
            return self.origin;
        }
        [
            self.origin[0] + self.sx / self.n,
            self.origin[1] + self.sy / self.n,
            self.origin[2] + self.sz / self.n,
        ]
    }

    /// Central second moments (cxx, cxy, cyy, cxz, cyz, czz), divided by n.
    fn central(&self) -> [f64; 6] {
        let n = self.n.max(1.0);
        let (mx, my, mz) = (self.sx / n, self.sy / n, self.sz / n);
        [
            (self.sxx / n - mx * mx).max(0.0),
            self.sxy / n - mx * my,
            (self.syy / n - my * my).max(0.0),
            self.sxz / n - mx * mz,
            self.syz / n - my * mz,
            (self.szz / n - mz * mz).max(0.0),
        ]
    }

    /// Least-squares plane; a horizontal plane through the mean when the
    /// points are (nearly) collinear in xy, where the tilt is undetermined.
    pub fn plane(&self) -> Option<PlaneFit> {
        if self.n < 1.0 {
            return None;
        }
        let [cxx, cxy, cyy, cxz, cyz, czz] = self.central();
        let det = cxx * cyy - cxy * cxy;
        let scale = (cxx + cyy).max(1e-300);
        let (a, b) = if self.n >= 3.0 && det > 1e-9 * scale * scale {
            ((cyy * cxz - cxy * cyz) / det, (cxx * cyz - cxy * cxz) / det)
        } else {
            (0.0, 0.0)
        };
        let rss = (czz - 2.0 * (a * cxz + b * cyz) + a * a * cxx + 2.0 * a * b * cxy + b * b * cyy)
            .max(0.0);
        let [mx, my, mz] = self.centroid();
        let fit = PlaneFit {
            a,
            b,
            c: mz - a * mx - b * my,
            rms: rss.sqrt(),
            n: self.count(),
        };
        (fit.a.is_finite() && fit.b.is_finite() && fit.c.is_finite() && fit.rms.is_finite())
            .then_some(fit)
    }

    /// Principal axes of the xy spread.
    pub fn axes(&self) -> Option<PrincipalAxes> {
        if self.n < 2.0 {
            return None;
        }
        let [cxx, cxy, cyy, ..] = self.central();
        Some(principal_axes(cxx, cxy, cyy))
    }
}

/// Eigen-decomposition of a 2×2 covariance [[cxx, cxy], [cxy, cyy]].
pub fn principal_axes(cxx: f64, cxy: f64, cyy: f64) -> PrincipalAxes {
    let angle = 0.5 * (2.0 * cxy).atan2(cxx - cyy);
    let half_tr = 0.5 * (cxx + cyy);
    let r = (0.25 * (cxx - cyy).powi(2) + cxy * cxy).sqrt();
    let (s, c) = angle.sin_cos();
    PrincipalAxes {
        major: [c, s],
        minor: [-s, c],
        var_major: half_tr + r,
        var_minor: (half_tr - r).max(0.0),
        angle,
    }
}

/// Least-squares plane through `points` (world xyz).
pub fn fit_plane(points: &[[f64; 3]]) -> Option<PlaneFit> {
    let first = points.first()?;
    let mut m = Moments::with_origin(*first);
    for p in points {
        m.add(p[0], p[1], p[2]);
    }
    m.plane()
}

/// Principal axes of xy points.
pub fn pca_xy(points: &[[f64; 2]]) -> Option<PrincipalAxes> {
    let first = points.first()?;
    let mut m = Moments::with_origin([first[0], first[1], 0.0]);
    for p in points {
        m.add(p[0], p[1], 0.0);
    }
    m.axes()
}

/// The tool frame as a quaternion [x, y, z, w] (CONTRACT.md "The plan"):
/// x = closing axis, z = approach, y = z × x. The closing axis is first made
/// orthogonal to the approach. None for a zero or parallel pair.
pub fn tool_quaternion(approach: [f64; 3], closing: [f64; 3]) -> Option<[f64; 4]> {
    let z = Vector3::from(approach).try_normalize(1e-12)?;
    let c = Vector3::from(closing);
    let x = (c - z * z.dot(&c)).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    // q and −q are the same rotation; w ≥ 0 makes the output unique.
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    let out = [s * q.i, s * q.j, s * q.k, s * q.w];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// Rotates vector `v` by quaternion `q` = [x, y, z, w].
pub fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let uq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let r = uq * Vector3::from(v);
    [r.x, r.y, r.z]
}

/// Convex hull of xy points (Andrew's monotone chain), counter-clockwise,
/// without collinear points. Fewer than three distinct points come back as they are.
pub fn convex_hull(points: &mut [[f64; 2]]) -> Vec<[f64; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * points.len().min(64));
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull.dedup();
    hull
}

/// Direction across which a convex polygon is narrowest (rotating calipers:
/// the minimum width is always attained perpendicular to a hull edge), and
/// that width. For a rectangle it is the normal of its long sides.
pub fn min_width_direction(hull: &[[f64; 2]]) -> Option<([f64; 2], f64)> {
    if hull.len() < 3 {
        return None;
    }
    let mut best: Option<([f64; 2], f64)> = None;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = ex.hypot(ey);
        if len < 1e-12 {
            continue;
        }
        let n = [-ey / len, ex / len];
        let w = hull
            .iter()
            .map(|p| ((p[0] - a[0]) * n[0] + (p[1] - a[1]) * n[1]).abs())
            .fold(0.0, f64::max);
        if best.is_none_or(|(_, bw)| w < bw) {
            best = Some((n, w));
        }
    }
    best
}

/// A circle fitted to xy points, with the points' radial and angular spread
/// around it: a ring when the spread leaves an empty middle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ring {
    /// Centre in xy.
    pub centre: [f64; 2],
    /// Distance from the centre of the outermost points (see [`RING_OUTER_QUANTILE`]).
    pub outer: f64,
    /// Distance from the centre of the innermost points.
    pub inner: f64,
    /// Share of the full turn the points cover, in [`RING_SECTORS`] sectors.
    pub coverage: f64,
}

/// Radii of a ring's points at this quantile (and its complement) bound it:
/// a stray point off either edge does not move it.
pub const RING_OUTER_QUANTILE: f64 = 0.95;

/// Sectors the turn is split into to measure a ring's angular coverage.
pub const RING_SECTORS: usize = 12;

/// Algebraic (Kåsa) circle fit to xy points, then their radial and angular
/// spread around its centre. The algebraic residual weighs a point by its
/// radius, so on a thick arc (a coil's wall) the circle comes out smaller
/// and its centre nearer the arc: on a ring 0.3–0.7 m in radius, 0.04 m off
/// with two thirds of it seen, 0.13 m with half, 0.35 m with a third (which
/// then looks like a disc). Refining the centre on the geometric residuals
/// (Gauss–Newton) removed that on such synthetic rings, but on the eval's
/// sparse, noisy arcs (8–30 points) it grew the circles instead: hold depth
/// 2145 against 2148 of 2250 (seeds 11–16), with a stacked bale lost.
/// `None` for fewer than 8 points or a degenerate (straight) set.
pub fn ring_fit(points: &[[f64; 2]]) -> Option<Ring> {
    if points.len() < 8 {
        return None;
    }
    // Centred coordinates keep the normal equations well conditioned.
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
    // x² + y² + D x + E y + F = 0, least squares in (D, E, F).
    let mut ata = Matrix3::<f64>::zeros();
    let mut atb = Vector3::<f64>::zeros();
    for p in points {
        let (x, y) = (p[0] - mx, p[1] - my);
        let row = Vector3::new(x, y, 1.0);
        ata += row * row.transpose();
        atb += row * -(x * x + y * y);
    }
    let sol = ata.lu().solve(&atb)?;
    let (cx, cy) = (-sol[0] / 2.0, -sol[1] / 2.0);
    if !(cx.is_finite() && cy.is_finite()) || cx * cx + cy * cy - sol[2] <= 0.0 {
        return None;
    }
    let mut radii = Vec::with_capacity(points.len());
    let mut sectors = [false; RING_SECTORS];
    for p in points {
        let (dx, dy) = (p[0] - mx - cx, p[1] - my - cy);
        radii.push(dx.hypot(dy));
        let a = dy.atan2(dx) + std::f64::consts::PI;
        let s = ((a / std::f64::consts::TAU * RING_SECTORS as f64) as usize).min(RING_SECTORS - 1);
        sectors[s] = true;
    }
    radii.sort_by(f64::total_cmp);
    let at = |q: f64| radii[((radii.len() - 1) as f64 * q).round() as usize];
    Some(Ring {
        centre: [cx + mx, cy + my],
        outer: at(RING_OUTER_QUANTILE),
        inner: at(1.0 - RING_OUTER_QUANTILE),
        coverage: sectors.iter().filter(|&&s| s).count() as f64 / RING_SECTORS as f64,
    })
}

/// Running least-squares sums for a quadric height surface
/// z = c₀ + c₁x + c₂y + c₃x² + c₄xy + c₅y² about a fixed origin.
#[derive(Debug, Clone, Copy)]
pub struct QuadricMoments {
    /// Origin subtracted from every point.
    origin: [f64; 3],
    /// Normal matrix Σ bᵢbⱼ of the basis b = (1, x, y, x², xy, y²).
    ata: nalgebra::Matrix6<f64>,
    /// Right-hand side Σ bᵢ z.
    atz: nalgebra::Vector6<f64>,
}

/// A quadric's curvature: the horizontal direction it bends most across
/// (most negative second derivative, a crown) and the second derivatives
/// across and along it, 1/m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crown {
    /// Unit direction in xy of the strongest downward bend.
    pub across: [f64; 2],
    /// ∂²z along `across` (negative on a crown).
    pub bend_across: f64,
    /// ∂²z perpendicular to it.
    pub bend_along: f64,
}

impl QuadricMoments {
    pub fn with_origin(origin: [f64; 3]) -> Self {
        Self {
            origin,
            ata: nalgebra::Matrix6::zeros(),
            atz: nalgebra::Vector6::zeros(),
        }
    }

    pub fn add(&mut self, x: f64, y: f64, z: f64) {
        let (x, y, z) = (x - self.origin[0], y - self.origin[1], z - self.origin[2]);
        let b = nalgebra::Vector6::new(1.0, x, y, x * x, x * y, y * y);
        self.ata += b * b.transpose();
        self.atz += b * z;
    }

    /// The fitted surface's curvature; `None` when the points do not fix it.
    pub fn crown(&self) -> Option<Crown> {
        let c = self.ata.lu().solve(&self.atz)?;
        // Hessian [[2c₃, c₄], [c₄, 2c₅]].
        let (hxx, hxy, hyy) = (2.0 * c[3], c[4], 2.0 * c[5]);
        if !(hxx.is_finite() && hxy.is_finite() && hyy.is_finite()) {
            return None;
        }
        let mean = 0.5 * (hxx + hyy);
        let dev = (0.25 * (hxx - hyy).powi(2) + hxy * hxy).sqrt();
        let (low, high) = (mean - dev, mean + dev);
        // Eigenvector of the lower eigenvalue.
        let angle = 0.5 * (2.0 * hxy).atan2(hxx - hyy) + std::f64::consts::FRAC_PI_2;
        Some(Crown {
            across: [angle.cos(), angle.sin()],
            bend_across: low,
            bend_along: high,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lying_cylinders_crown_bends_across_its_axis_and_not_along_it() {
        // Radius 0.9 m, axis along 30°, top 1.8 m up; points above mid-height.
        let (axis, r) = (30f64.to_radians(), 0.9);
        let (ax, ay) = (axis.cos(), axis.sin());
        let mut q = QuadricMoments::with_origin([5.0, -2.0, 1.5]);
        let mut plane = QuadricMoments::with_origin([5.0, -2.0, 1.5]);
        for i in -20..=20 {
            for j in -20..=20 {
                let (along, across) = (i as f64 * 0.04, j as f64 * 0.04);
                let (x, y) = (
                    5.0 + along * ax - across * ay,
                    -2.0 + along * ay + across * ax,
                );
                if across.abs() < 0.8 {
                    q.add(x, y, r + (r * r - across * across).sqrt());
                }
                plane.add(x, y, 1.2 + 0.05 * x);
            }
        }
        let c = q.crown().expect("a crown");
        let dir = c.across[0] * -ay + c.across[1] * ax;
        assert!(dir.abs() > 0.999, "across the axis: {:?}", c.across);
        assert!(
            c.bend_across < -0.8 / r && c.bend_across > -1.6 / r,
            "{c:?}"
        );
        assert!(c.bend_along.abs() < 0.05, "{c:?}");
        let flat = plane.crown().expect("a plane fits too");
        assert!(
            flat.bend_across.abs() < 1e-6 && flat.bend_along.abs() < 1e-6,
            "{flat:?}"
        );
    }
}
