//! Seams between loads stowed side by side, seen in the points.
//!
//! Loads of nearly one height standing a few centimetres apart merge into one
//! top layer: the height map's cells straddle the gap and take the loads'
//! tops as their maxima, so the gap leaves no mark on the cells and the
//! segmentation's necks and steps see one load whose centre lies in the gap.
//! The points still show it: the gap's floor lies far below the tops, its
//! mixed pixels are dropped as flying, and the near load's face hides the
//! rest, so across the gap the top's points thin out to nothing along a
//! straight line. [`split_at_seams`] projects a layer's upper points onto a
//! set of directions and cuts the layer where a window about a pixel wide
//! holds a small share of the points its neighbouring windows hold.

use super::cloud::Cloud;
use super::fit::{convex_hull, min_width_direction, PlaneFit};
use super::heightmap::HeightMap;
use super::pixel_area;
use super::segment::{is_thick, top_height, Object, Segmentation, NONE};
use crate::camera::CameraModel;

/// Directions tried for a seam: across and along the layer's convex hull's
/// narrowest direction (loads stowed side by side share their faces'
/// directions, and the merged layer's outline follows them), each turned by
/// these angles, degrees, for the hull's error on coarse cells. A seam 2 m
/// long seen 7° off smears by 0.24 m, more than the gap.
const SEAM_TURNS_DEG: [f64; 7] = [-6.0, -4.0, -2.0, 0.0, 2.0, 4.0, 6.0];
/// Points above this share of a layer's top height count: a gap's floor and
/// the lower part of its walls lie below it, the valleys between a single
/// tier of pipes above it.
const UPPER_SHARE: f64 = 0.35;
/// Largest share of the points beside it a seam's window may hold. Hold
/// successes of 2250 (seeds 11–16, test splits), against no seams: depth 2134
/// → 2143 at 0.15, 0.2 and 0.25 alike (2140 at 0.1); rgbd 2129 → 2145 at 0.2.
const SEAM_RATIO: f64 = 0.2;
/// Width of the seam's window, in pixel footprints. Pixels sample a level top
/// in rows one footprint apart; a window of one footprint falls between two
/// rows at random on noise-free depth, and the rows' regular comb read as
/// seams everywhere. A gap shows as a band at least a footprint and a half
/// empty (the gap and its flying pixels).
const SEAM_WINDOW_PIXELS: f64 = 1.0;
/// Least mean count of points in the windows beside a seam for its emptiness
/// to tell.
const MIN_BESIDE: f64 = 8.0;
/// Each third of a seam's length may hold this many times the seam's share.
const THIRD_RATIO_FACTOR: f64 = 2.0;

/// What a seam test needs besides the segmentation.
pub(crate) struct SeamInput<'a> {
    /// The grid the layers' cells index.
    pub hm: &'a HeightMap,
    /// Cell heights above the floor.
    pub h: &'a [f32],
    /// The frame's points, whose density shows the seams.
    pub cloud: &'a Cloud,
    /// Height-map cell of each point, [`NONE`] for points off the map.
    pub point_cell: &'a [u32],
    /// The floor plane, for the points' heights.
    pub floor: PlaneFit,
    /// The camera, for a pixel's footprint on a load's top.
    pub camera: &'a CameraModel,
    /// Smallest object, cells.
    pub min_cells: usize,
    /// Height noise σ, metres.
    pub sigma: f64,
}

/// Splits every unit top layer of `seg` along seams in its points, twice at
/// most per layer (three loads in a row).
pub(crate) fn split_at_seams(seg: &mut Segmentation, input: &SeamInput) {
    // Upper points of each object's layer: x, y and height over the floor.
    let mut pts: Vec<Vec<[f64; 3]>> = vec![Vec::new(); seg.objects.len()];
    for (i, &k) in input.point_cell.iter().enumerate() {
        if k == NONE {
            continue;
        }
        let o = seg.object_of_cell[k as usize];
        if o == NONE {
            continue;
        }
        // On a fused frame the prediction fills the gap's lost returns at
        // about the tops' height: only measured points show the gap.
        if !input.cloud.measured[i] {
            continue;
        }
        let (x, y) = (input.cloud.x[i] as f64, input.cloud.y[i] as f64);
        let hp = input.cloud.z[i] as f64 - input.floor.z_at(x, y);
        if hp >= UPPER_SHARE * seg.objects[o as usize].top_h as f64 {
            pts[o as usize].push([x, y, hp]);
        }
    }
    let mut objects: Vec<Object> = Vec::with_capacity(seg.objects.len());
    for (o, p) in std::mem::take(&mut seg.objects).into_iter().zip(pts) {
        split(o, p, input, 2, &mut objects);
    }
    seg.object_of_cell.iter_mut().for_each(|c| *c = NONE);
    for (oi, o) in objects.iter().enumerate() {
        for &c in &o.cells {
            seg.object_of_cell[c as usize] = oi as u32;
        }
    }
    seg.objects = objects;
}

fn split(o: Object, pts: Vec<[f64; 3]>, input: &SeamInput, depth: u32, out: &mut Vec<Object>) {
    let hm = input.hm;
    let (x, y) = hm.centre(o.cells[0] as usize);
    let pixel = pixel_area(
        input.camera,
        [x, y, input.floor.z_at(x, y) + o.top_h as f64],
    )
    .sqrt();
    let Some((d, cut)) = (depth > 0)
        .then(|| seam(&pts, pixel, SEAM_RATIO, input.sigma))
        .flatten()
    else {
        out.push(o);
        return;
    };
    let side = |c: u32| {
        let (x, y) = hm.centre(c as usize);
        x * d[0] + y * d[1] >= cut
    };
    let (far, near): (Vec<u32>, Vec<u32>) = o.cells.iter().partition(|&&c| side(c));
    if near.len() < input.min_cells
        || far.len() < input.min_cells
        || !is_thick(hm, &near)
        || !is_thick(hm, &far)
    {
        out.push(o);
        return;
    }
    let (flank_far, flank_near): (Vec<u32>, Vec<u32>) = o.flank.iter().partition(|&&c| side(c));
    let (pts_far, pts_near): (Vec<[f64; 3]>, Vec<[f64; 3]>) = pts
        .into_iter()
        .partition(|q| q[0] * d[0] + q[1] * d[1] >= cut);
    for (cells, flank, pts) in [(near, flank_near, pts_near), (far, flank_far, pts_far)] {
        let part = Object {
            segment: o.segment,
            top_h: top_height(input.h, &cells),
            peak_h: cells
                .iter()
                .map(|&c| input.h[c as usize])
                .fold(f32::MIN, f32::max),
            cut_h: o.cut_h,
            hidden_rim: o.hidden_rim,
            cells,
            flank,
        };
        split(part, pts, input, depth - 1, out);
    }
}

/// The emptiest straight line across `pts` (x, y, height over the floor):
/// (direction, offset along it) where a window one `pixel` wide holds less
/// than `ratio` of the mean of the windows beside it, each side of it holding
/// a fifth of the points. A gap between two loads runs across the whole
/// layer, so the line must be as empty in each third of its length: a hole in
/// the middle of one load (a standing coil's eye) is not. And it is no ridge:
/// a band the sensor lost along a lying coil's polished crown is higher than
/// the top beside it, where a gap between two loads lies between tops that are
/// level (crates) or fall towards it (round loads).
fn seam(pts: &[[f64; 3]], pixel: f64, ratio: f64, sigma: f64) -> Option<([f64; 2], f64)> {
    let n = pts.len();
    if n < 40 {
        return None;
    }
    let w = SEAM_WINDOW_PIXELS * pixel.max(1e-3);
    let mut best: Option<(f64, [f64; 2], f64, f64)> = None;
    let mut hull_pts: Vec<[f64; 2]> = pts.iter().map(|q| [q[0], q[1]]).collect();
    let hull = convex_hull(&mut hull_pts);
    let (normal, _) = min_width_direction(&hull)?;
    let base = normal[1].atan2(normal[0]);
    let mut s: Vec<f64> = Vec::with_capacity(n);
    let turns = SEAM_TURNS_DEG
        .iter()
        .flat_map(|t| [t.to_radians(), t.to_radians() + std::f64::consts::FRAC_PI_2]);
    for turn in turns {
        let a = base + turn;
        let d = [a.cos(), a.sin()];
        s.clear();
        s.extend(pts.iter().map(|q| q[0] * d[0] + q[1] * d[1]));
        s.sort_by(|a, b| a.total_cmp(b));
        let count =
            |lo: f64, hi: f64| s.partition_point(|&v| v < hi) - s.partition_point(|&v| v < lo);
        // Pixels near the nadir sample a level top in rows; along a
        // direction square to them the points' offsets come as a comb, a row
        // every footprint or so, whose gaps a window one footprint wide can
        // fall into. Where the sorted offsets mostly jump from row to row,
        // the window spans one and a half rows.
        let w = comb_window(&s, w);
        let (lo, hi) = (s[n / 5], s[n - 1 - n / 5]);
        let mut c = lo;
        while c <= hi {
            let inside = count(c - w / 2.0, c + w / 2.0) as f64;
            let beside = 0.5 * (count(c - 2.0 * w, c - w) + count(c + w, c + 2.0 * w)) as f64;
            if beside >= MIN_BESIDE {
                let r = inside / beside;
                if r < ratio && best.is_none_or(|b| r < b.0) {
                    best = Some((r, d, c, w));
                }
            }
            c += w / 4.0;
        }
    }
    let (_, d, c, w) = best?;
    let along = |q: &[f64; 3]| q[0] * d[0] + q[1] * d[1];
    // Empty in each third of its length.
    let mut ts: Vec<f64> = pts.iter().map(|q| -q[0] * d[1] + q[1] * d[0]).collect();
    ts.sort_by(|a, b| a.total_cmp(b));
    let bounds = [f64::MIN, ts[n / 3], ts[2 * n / 3], f64::MAX];
    for third in bounds.windows(2) {
        let (mut inside, mut beside) = (0.0, 0.0);
        for q in pts {
            let t = -q[0] * d[1] + q[1] * d[0];
            if t < third[0] || t >= third[1] {
                continue;
            }
            let off = (along(q) - c).abs();
            if off < w / 2.0 {
                inside += 1.0;
            } else if off >= w && off < 2.0 * w {
                beside += 0.5;
            }
        }
        if beside < MIN_BESIDE / 3.0 || inside >= THIRD_RATIO_FACTOR * ratio * beside {
            return None;
        }
    }
    // No ridge: the top next to the line is no higher than farther out, on
    // either side.
    let mean_h = |lo: f64, hi: f64| {
        let (mut sum, mut m) = (0.0, 0.0);
        for q in pts {
            let off = (along(q) - c).abs();
            if off >= lo && off < hi {
                sum += q[2];
                m += 1.0;
            }
        }
        (m > 0.0).then(|| sum / m)
    };
    if let (Some(near), Some(far)) = (mean_h(w, 3.0 * w), mean_h(3.0 * w, 8.0 * w)) {
        if near > far + sigma {
            return None;
        }
    }
    Some((d, c))
}

/// The seam window along one direction: `w`, or one and a half row spacings
/// where the sorted offsets `s` come in rows (most steps between neighbours
/// longer than a quarter of `w`, as many as the span holds footprints).
fn comb_window(s: &[f64], w: f64) -> f64 {
    let mut steps: Vec<f64> = s
        .windows(2)
        .map(|p| p[1] - p[0])
        .filter(|&g| g > 0.25 * w)
        .collect();
    let span = s.last().copied().unwrap_or(0.0) - s.first().copied().unwrap_or(0.0);
    if steps.is_empty() || (steps.len() as f64) < 0.5 * span / w {
        return w;
    }
    let mid = steps.len() / 2;
    let (_, row, _) = steps.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    w.max(1.5 * *row)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a 5 cm grid over [x0, x1] × [y0, y1] at height `z(x, y)`.
    fn grid(x: (f64, f64), y: (f64, f64), z: impl Fn(f64, f64) -> f64) -> Vec<[f64; 3]> {
        let mut p = Vec::new();
        let mut xi = x.0;
        while xi <= x.1 + 1e-9 {
            let mut yi = y.0;
            while yi <= y.1 + 1e-9 {
                p.push([xi, yi, z(xi, yi)]);
                yi += 0.05;
            }
            xi += 0.05;
        }
        p
    }

    #[test]
    fn a_gap_between_two_level_tops_is_a_seam_and_touching_tops_are_not() {
        // Two crates 1.0 m tall, 1.0 and 0.8 m wide along x, 1.6 m long in y,
        // 0.12 m apart.
        let mut pts = grid((0.0, 1.0), (0.0, 1.6), |_, _| 1.0);
        pts.extend(grid((1.12, 1.92), (0.0, 1.6), |_, _| 1.02));
        let (d, cut) = seam(&pts, 0.05, 0.2, 0.02).expect("the gap is a seam");
        assert!(d[0].abs() > 0.99, "across the gap: {d:?}");
        assert!(
            (cut * d[0].signum() - 1.06).abs() < 0.05,
            "in the gap: {cut}"
        );
        // The same crates touching: one top, no seam.
        let mut touching = grid((0.0, 1.0), (0.0, 1.6), |_, _| 1.0);
        touching.extend(grid((1.05, 1.85), (0.0, 1.6), |_, _| 1.02));
        assert_eq!(seam(&touching, 0.05, 0.2, 0.02), None);
    }

    #[test]
    fn bands_lost_along_a_round_crown_or_short_of_a_loads_edge_are_no_seams() {
        // A lying coil of radius 0.8 along y, its crown's returns lost over 0.1 m.
        let crown = grid((-0.7, 0.7), (0.0, 1.6), |x, _| 0.8 + (0.64 - x * x).sqrt())
            .into_iter()
            .filter(|q| q[0].abs() > 0.05)
            .collect::<Vec<_>>();
        assert_eq!(seam(&crown, 0.05, 0.2, 0.02), None);
        // A crate 1.6 × 2.4 m whose returns are lost over a band 0.15 m wide
        // that stops 0.6 m short of one edge: one load, not two.
        let band = grid((0.0, 1.6), (0.0, 2.4), |_, _| 1.0)
            .into_iter()
            .filter(|q| !((0.72..0.88).contains(&q[0]) && q[1] > 0.62))
            .collect::<Vec<_>>();
        assert_eq!(seam(&band, 0.05, 0.2, 0.02), None);
    }
}
