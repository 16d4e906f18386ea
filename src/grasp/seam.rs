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
//! holds a small share of the points its neighbouring windows hold. A gap
//! wider than those windows between tall loads seen at coarse pixels is a
//! band with no points at all across the layer ([`empty_band`]).

use super::cloud::Cloud;
use super::fit::{convex_hull, min_width_direction, PlaneFit};
use super::heightmap::{HeightMap, UNKNOWN};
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
/// Least width, in pixel footprints, of a band with no points at all across a
/// layer for it to be a gap ([`empty_band`]).
const BAND_PIXELS: f64 = 1.0;
/// Points each side of an empty band must hold within [`BAND_EDGE_PIXELS`]
/// of it: the band lies between two tops, not off a layer's edge.
const BAND_EDGE_POINTS: usize = 3;
/// Width of a band's edges, in pixel footprints.
const BAND_EDGE_PIXELS: f64 = 1.5;
/// Farthest the point nearest a band's middle may lie beyond its edge, in
/// pixel footprints: farther, the band opens into a hole there. Hold rgbd
/// 2157 → 2158 of 2250 (seeds 11–16) against 1.5, a standing coil's bore
/// no longer split (0.75 alike); hold depth 2160 at 0.75, 1 and 1.5.
const BAND_MIDDLE_PIXELS: f64 = 1.0;
/// Largest length of a part across a band, over its length along the band.
/// Loads stowed side by side part along their long sides; a long load (a pipe
/// bundle 6–12 m long, 0.3–1 m wide) cut across its length at a band one
/// footprint wide is a gap in the pixels' sampling. Hold depth successes of
/// 2250 (seeds 11–16, test splits), before the two rules below, against no
/// band test (2153): 2139 with no limit (pipe bundles cut across, `stable`),
/// 2156 with both parts above 3, 2158 with either part above 2.5.
const MAX_BAND_PART_ELONGATION: f64 = 2.5;
/// Least length of a part across a band, over its length along it: a strip
/// narrower than this is one load's flank beyond a band of lost returns (a
/// lying coil's, 0.28 m across and 1.6 m along it, hold seed 13 attempt 9,
/// fused), not a load of its own. Hold rgbd 2156 of 2250 (seeds 11–16)
/// either way: that coil fixed, a stacked coil the band had fixed by chance
/// lost; hold depth 2160 either way.
const MIN_BAND_PART_ASPECT: f64 = 0.2;
/// Least known cells of a layer for a step across it ([`height_step`]).
const STEP_MIN_CELLS: usize = 20;
/// Width of the windows beside a step, in cells.
const STEP_WINDOW_CELLS: f64 = 2.0;
/// Least cells in each window beside a step.
const STEP_WINDOW_MIN_CELLS: usize = 3;
/// Least step, in noise σ ... Hold depth successes of 2250 (seeds 11–16,
/// test splits): 2160 without the step, 2162 at 3σ, 2163 at 2 and 1.5σ.
const STEP_SIGMAS: f64 = 2.0;
/// ... and in metres.
const MIN_STEP: f64 = 0.1;
/// Largest change between a window beside a step and the next one out, as a
/// share of the step (2162 at 0.5: a stacked coil's flank cut).
const STEP_FLAT_SHARE: f64 = 0.3;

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
    let cut = if depth > 0 {
        seam(&pts, pixel, SEAM_RATIO, input.sigma).or_else(|| layer_step(&o, input))
    } else {
        None
    };
    let Some((d, cut)) = cut else {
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
            shouldered: o.shouldered,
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
/// the middle of one load (a standing coil's eye) is not. And it is no ridge
/// ([`is_ridge`]). Where no window qualifies, a band with no points at all
/// may ([`empty_band`]).
fn seam(pts: &[[f64; 3]], pixel: f64, ratio: f64, sigma: f64) -> Option<([f64; 2], f64)> {
    if pts.len() < 40 {
        return None;
    }
    let base = narrowest_angle(pts)?;
    windowed_seam(pts, pixel, ratio, sigma, base).or_else(|| empty_band(pts, pixel, sigma, base))
}

/// A straight step across a layer's cell tops ([`height_step`]), for layers
/// of at least [`STEP_MIN_CELLS`] known cells.
fn layer_step(o: &Object, input: &SeamInput) -> Option<([f64; 2], f64)> {
    let hm = input.hm;
    let tops: Vec<[f64; 3]> = o
        .cells
        .iter()
        .filter(|&&c| input.h[c as usize] > UNKNOWN)
        .map(|&c| {
            let (x, y) = hm.centre(c as usize);
            [x, y, input.h[c as usize] as f64]
        })
        .collect();
    if tops.len() < STEP_MIN_CELLS {
        return None;
    }
    let base = narrowest_angle(&tops)?;
    height_step(&tops, hm.cell, input.sigma, base)
}

/// The angle of the narrowest direction of the xy of `pts` (its convex
/// hull's), where the seam's directions start.
fn narrowest_angle(pts: &[[f64; 3]]) -> Option<f64> {
    let mut xy: Vec<[f64; 2]> = pts.iter().map(|q| [q[0], q[1]]).collect();
    let (normal, _) = min_width_direction(&convex_hull(&mut xy))?;
    Some(normal[1].atan2(normal[0]))
}

/// The largest straight step in `tops` (cell centres and top heights over the
/// floor, cells `cell` wide) in one of the seam's directions from `base`:
/// (direction, offset along it). Loads of different heights stowed touching
/// or a few centimetres apart (pipe bundles 0.52 and 0.67 m tall; timber
/// packs of 0.59, 0.90 and 0.71 m) are one layer: the cells' steps between
/// them stay under the segmentation's threshold (4σ, 0.2–0.36 m under σ of
/// 5–9 cm), the layer reaches a finger depth down, and the jaws closed across
/// both (`stable`) or found the pair too wide (`no_grasp`). The mean top of
/// [`STEP_WINDOW_CELLS`] cells beside the line must differ across it by
/// [`STEP_SIGMAS`] σ and [`MIN_STEP`] at least, the next windows out must be
/// level with them ([`STEP_FLAT_SHARE`]: a round load's flank falls away all
/// along, a step falls at once), and each third of the line's length must step
/// the same way by half as much. Cell tops, not points: a load's side faces
/// seen obliquely lower the points' mean by its edges, and on points the
/// test cut level tops of single loads (hold depth 2153 against 2160 without
/// it, seeds 11–16).
fn height_step(tops: &[[f64; 3]], cell: f64, sigma: f64, base: f64) -> Option<([f64; 2], f64)> {
    let n = tops.len();
    let w = STEP_WINDOW_CELLS * cell;
    let min_step = (STEP_SIGMAS * sigma).max(MIN_STEP);
    let mut best: Option<(f64, [f64; 2], f64)> = None;
    let mut sh: Vec<(f64, f64)> = Vec::with_capacity(n);
    let mut prefix: Vec<f64> = Vec::with_capacity(n + 1);
    for d in seam_directions(base) {
        sh.clear();
        sh.extend(tops.iter().map(|q| (q[0] * d[0] + q[1] * d[1], q[2])));
        sh.sort_by(|a, b| a.0.total_cmp(&b.0));
        prefix.clear();
        prefix.push(0.0);
        for &(_, h) in &sh {
            prefix.push(prefix[prefix.len() - 1] + h);
        }
        let mean = |lo: f64, hi: f64| {
            let i = sh.partition_point(|p| p.0 < lo);
            let j = sh.partition_point(|p| p.0 < hi);
            (j >= i + STEP_WINDOW_MIN_CELLS).then(|| (prefix[j] - prefix[i]) / (j - i) as f64)
        };
        let (lo, hi) = (sh[n / 5].0, sh[n - 1 - n / 5].0);
        let mut c = lo;
        while c <= hi {
            if let (Some(l2), Some(l), Some(r), Some(r2)) = (
                mean(c - 2.0 * w, c - w),
                mean(c - w, c),
                mean(c, c + w),
                mean(c + w, c + 2.0 * w),
            ) {
                let step = (r - l).abs();
                if step >= min_step
                    && (l2 - l).abs() <= STEP_FLAT_SHARE * step
                    && (r2 - r).abs() <= STEP_FLAT_SHARE * step
                    && best.is_none_or(|b| step > b.0)
                {
                    best = Some((step, d, c));
                }
            }
            c += w / 4.0;
        }
    }
    let (step, d, c) = best?;
    let along = |q: &[f64; 3]| q[0] * d[0] + q[1] * d[1] - c;
    let across = |q: &[f64; 3]| -q[0] * d[1] + q[1] * d[0];
    let mut ts: Vec<f64> = tops.iter().map(across).collect();
    ts.sort_by(|a, b| a.total_cmp(b));
    let bounds = [f64::MIN, ts[n / 3], ts[2 * n / 3], f64::MAX];
    let mut rise = 0.0;
    for third in bounds.windows(2) {
        let (mut sum_l, mut n_l, mut sum_r, mut n_r) = (0.0, 0.0, 0.0, 0.0);
        for q in tops
            .iter()
            .filter(|q| (third[0]..third[1]).contains(&across(q)))
        {
            let o = along(q);
            if (-w..0.0).contains(&o) {
                sum_l += q[2];
                n_l += 1.0;
            } else if (0.0..w).contains(&o) {
                sum_r += q[2];
                n_r += 1.0;
            }
        }
        if n_l < 2.0 || n_r < 2.0 {
            return None;
        }
        let diff = sum_r / n_r - sum_l / n_l;
        if diff.abs() < 0.5 * step || (rise != 0.0 && diff.signum() != rise) {
            return None;
        }
        rise = diff.signum();
    }
    Some((d, c))
}

/// [`seam`]'s windows, in directions from `base` (the hull's narrowest).
fn windowed_seam(
    pts: &[[f64; 3]],
    pixel: f64,
    ratio: f64,
    sigma: f64,
    base: f64,
) -> Option<([f64; 2], f64)> {
    let n = pts.len();
    let w = SEAM_WINDOW_PIXELS * pixel.max(1e-3);
    let mut best: Option<(f64, [f64; 2], f64, f64)> = None;
    let mut s: Vec<f64> = Vec::with_capacity(n);
    for d in seam_directions(base) {
        project_sorted(pts, d, &mut s);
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
    (!is_ridge(pts, d, c, w, 3.0 * w, 8.0 * w, sigma)).then_some((d, c))
}

/// Whether the top next to the line `d · p = c` (offsets `near_from` to `far_from`
/// from it, either side) stands more than `sigma` higher than farther out (up to
/// `far_to`): a band the sensor lost along a lying coil's polished crown, or
/// along a pipe's, is higher than the top beside it, where a gap between two
/// loads lies between tops that are level (crates) or fall towards it (round
/// loads).
fn is_ridge(
    pts: &[[f64; 3]],
    d: [f64; 2],
    c: f64,
    near_from: f64,
    far_from: f64,
    far_to: f64,
    sigma: f64,
) -> bool {
    let mean_h = |lo: f64, hi: f64| {
        let (mut sum, mut m) = (0.0, 0.0);
        for q in pts {
            let off = (q[0] * d[0] + q[1] * d[1] - c).abs();
            if off >= lo && off < hi {
                sum += q[2];
                m += 1.0;
            }
        }
        (m > 0.0).then(|| sum / m)
    };
    match (mean_h(near_from, far_from), mean_h(far_from, far_to)) {
        (Some(near), Some(far)) => near > far + sigma,
        _ => false,
    }
}

/// The widest band at least [`BAND_PIXELS`] footprints wide (one and a half
/// rows where the points come in rows, as in [`comb_window`]) that holds no
/// point at all, straight across `pts` in one of the seam's directions from
/// `base` (the hull's narrowest), each side of it holding a fifth of the
/// points: (direction, offset along it). [`seam`]'s windows find gaps a pixel
/// or two wide; a wider gap between tall loads is seen at coarse pixels as
/// a band one to three footprints wide (steel drums 0.88 m tall stowed
/// 0.1–0.3 m apart, seen at 0.08–0.1 m a pixel), which the windows beside it
/// fall into, and the height map's cells straddling it hold the tops: the
/// drums merged into one load whose centre lay in the gap (`no_object`). No
/// point inside means no lost band can be told from the gap by its share; the
/// band must instead lie between two tops ([`BAND_EDGE_POINTS`]), be no
/// ridge ([`is_ridge`]), part no long load across its length
/// ([`MAX_BAND_PART_ELONGATION`]) nor cut a strip off one
/// ([`MIN_BAND_PART_ASPECT`]), and not open into a hole in its middle (a
/// coil's bore).
fn empty_band(pts: &[[f64; 3]], pixel: f64, sigma: f64, base: f64) -> Option<([f64; 2], f64)> {
    let n = pts.len();
    let mut best: Option<(f64, [f64; 2], f64)> = None;
    let mut s: Vec<f64> = Vec::with_capacity(n);
    for d in seam_directions(base) {
        project_sorted(pts, d, &mut s);
        // Points in rows leave empty bands between the rows.
        let least = comb_window(&s, BAND_PIXELS * pixel);
        for i in n / 5..n - 1 - n / 5 {
            let gap = s[i + 1] - s[i];
            if gap >= least && best.is_none_or(|b| gap > b.0) {
                best = Some((gap, d, 0.5 * (s[i] + s[i + 1])));
            }
        }
    }
    let (gap, d, c) = best?;
    let half = gap / 2.0;
    let along = |q: &[f64; 3]| q[0] * d[0] + q[1] * d[1] - c;
    let across = |q: &[f64; 3]| -q[0] * d[1] + q[1] * d[0];
    let mut offsets: Vec<f64> = Vec::with_capacity(n);
    let mut lengths: Vec<f64> = Vec::with_capacity(n);
    for sign in [1.0, -1.0] {
        let side = pts.iter().filter(|q| sign * along(q) > 0.0);
        let edge = side
            .clone()
            .filter(|q| sign * along(q) < half + BAND_EDGE_PIXELS * pixel)
            .count();
        if edge < BAND_EDGE_POINTS {
            return None;
        }
        offsets.clear();
        offsets.extend(side.clone().map(along));
        lengths.clear();
        lengths.extend(side.map(across));
        let (part_across, part_along) = (spread(&mut offsets), spread(&mut lengths));
        if part_across > MAX_BAND_PART_ELONGATION * part_along
            || part_across < MIN_BAND_PART_ASPECT * part_along
        {
            return None;
        }
    }
    // A band between two tops is as wide in its middle as at its edges; one
    // that opens into a hole there runs through a bore (a coil stowed eye to
    // sky whose returns were lost along a stripe; hold seed 14 attempt 110,
    // fused).
    lengths.clear();
    lengths.extend(pts.iter().map(across));
    let mid = quantile(&mut lengths, 0.5);
    let nearest = pts
        .iter()
        .map(|q| along(q).hypot(across(q) - mid))
        .fold(f64::INFINITY, f64::min);
    if nearest > half + BAND_MIDDLE_PIXELS * pixel {
        return None;
    }
    let near = half + 2.0 * pixel;
    (!is_ridge(pts, d, c, half, near, near + 5.0 * pixel, sigma)).then_some((d, c))
}

/// The `f` quantile of `v` (reordered), 0 for none.
fn quantile(v: &mut [f64], f: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f64 * f) as usize;
    *v.select_nth_unstable_by(k, |a, b| a.total_cmp(b)).1
}

/// The 5–95 % spread of `v` (reordered).
fn spread(v: &mut [f64]) -> f64 {
    quantile(v, 0.95) - quantile(v, 0.05)
}

/// The seam's unit directions from `base`, the hull's narrowest (radians):
/// across and along it, each turned by [`SEAM_TURNS_DEG`].
fn seam_directions(base: f64) -> impl Iterator<Item = [f64; 2]> {
    SEAM_TURNS_DEG
        .iter()
        .flat_map(|t| [t.to_radians(), t.to_radians() + std::f64::consts::FRAC_PI_2])
        .map(move |turn| {
            let a = base + turn;
            [a.cos(), a.sin()]
        })
}

/// The offsets of `pts` along `d`, sorted, into `s`.
fn project_sorted(pts: &[[f64; 3]], d: [f64; 2], s: &mut Vec<f64>) {
    s.clear();
    s.extend(pts.iter().map(|q| q[0] * d[0] + q[1] * d[1]));
    s.sort_by(|a, b| a.total_cmp(b));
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

    /// Points a `step` apart inside the disc of `radius` about `c`, at `z`:
    /// a lattice, each point moved by up to a third of `step` as pixels
    /// sample a top seen obliquely.
    fn disc(c: [f64; 2], radius: f64, step: f64, z: f64) -> Vec<[f64; 3]> {
        let k = (radius / step).ceil() as i32;
        let mut pts = Vec::new();
        for i in -k..=k {
            for j in -k..=k {
                let h = ((i * 7919 + j * 104_729).rem_euclid(997)) as f64 / 997.0;
                let (dx, dy) = (
                    (h - 0.5) * step / 1.5,
                    ((h * 13.0) % 1.0 - 0.5) * step / 1.5,
                );
                let (x, y) = (i as f64 * step + dx, j as f64 * step + dy);
                if x.hypot(y) <= radius {
                    pts.push([c[0] + x, c[1] + y, z]);
                }
            }
        }
        pts
    }

    #[test]
    fn a_gap_wider_than_the_windows_between_two_drums_is_an_empty_band() {
        // Two drums 0.6 m across and 0.88 m tall, 0.16 m apart, seen at 0.1 m
        // a pixel: too few points a window for the seam's windows.
        let mut pts = disc([0.0, 0.0], 0.3, 0.1, 0.88);
        pts.extend(disc([0.76, 0.0], 0.3, 0.1, 0.88));
        let (d, cut) = seam(&pts, 0.1, 0.2, 0.01).expect("the gap is a band");
        assert!(d[0].abs() > 0.99, "across the gap: {d:?}");
        assert!(
            (cut * d[0].signum() - 0.38).abs() < 0.06,
            "in the gap: {cut}"
        );
        // One round top as wide as the pair: no band.
        let one = disc([0.0, 0.0], 0.68, 0.1, 0.88);
        assert_eq!(seam(&one, 0.1, 0.2, 0.01), None);
    }

    #[test]
    fn an_empty_band_across_a_long_loads_length_is_no_gap() {
        // A pipe bundle's top tier, 6 m long in x and 0.6 m wide, with a row
        // of pixels lost across it 0.12 m wide.
        let across = grid((0.0, 6.0), (0.0, 0.6), |_, _| 0.6)
            .into_iter()
            .filter(|q| !(2.94..3.06).contains(&q[0]))
            .collect::<Vec<_>>();
        assert_eq!(empty_band(&across, 0.05, 0.01, 0.0), None);
    }

    #[test]
    fn an_empty_band_through_a_rings_bore_or_cutting_a_strip_off_a_top_is_no_gap() {
        // A coil stowed eye to sky, 1.6 m across around a 0.6 m bore, its
        // returns lost along a stripe 0.16 m wide across it.
        let ring = disc([0.0, 0.0], 0.8, 0.1, 1.0)
            .into_iter()
            .filter(|q| q[0].hypot(q[1]) >= 0.3 && q[0].abs() > 0.08)
            .collect::<Vec<_>>();
        assert_eq!(empty_band(&ring, 0.1, 0.01, 0.0), None);
        // A level top 1.0 m across and 1.6 m along, a band lost 0.25 m in from
        // one edge: the strip beyond it is no load.
        let strip = grid((0.0, 1.0), (0.0, 1.6), |_, _| 1.0)
            .into_iter()
            .filter(|q| !(0.2..0.32).contains(&q[0]))
            .collect::<Vec<_>>();
        assert_eq!(empty_band(&strip, 0.05, 0.01, 0.0), None);
        // The same band across the middle parts two loads.
        let middle = grid((0.0, 1.0), (0.0, 1.6), |_, _| 1.0)
            .into_iter()
            .filter(|q| !(0.44..0.56).contains(&q[0]))
            .collect::<Vec<_>>();
        assert!(empty_band(&middle, 0.05, 0.01, 0.0).is_some());
    }

    /// Cell tops on a `cell` grid over [x0, x1] × [y0, y1] at height `z(x, y)`.
    fn cells(
        x: (f64, f64),
        y: (f64, f64),
        cell: f64,
        z: impl Fn(f64, f64) -> f64,
    ) -> Vec<[f64; 3]> {
        let mut p = Vec::new();
        let mut i = 0.0;
        while x.0 + i * cell <= x.1 + 1e-9 {
            let mut j = 0.0;
            while y.0 + j * cell <= y.1 + 1e-9 {
                let (xi, yj) = (x.0 + i * cell, y.0 + j * cell);
                p.push([xi, yj, z(xi, yj)]);
                j += 1.0;
            }
            i += 1.0;
        }
        p
    }

    #[test]
    fn loads_of_two_heights_touching_step_and_a_round_top_does_not() {
        // Timber packs 0.59 and 0.90 m tall, 1.1 m wide along x, touching,
        // 2.7 m long in y, on 0.15 m cells, with ±3 cm of noise (σ 0.03).
        let noise = |x: f64, y: f64| 0.03 * ((x * 37.0 + y * 91.0).sin());
        let mut tops = cells((0.0, 1.05), (0.0, 2.7), 0.15, |x, y| 0.59 + noise(x, y));
        tops.extend(cells((1.2, 2.25), (0.0, 2.7), 0.15, |x, y| {
            0.90 + noise(x, y)
        }));
        let (d, cut) = height_step(&tops, 0.15, 0.03, 0.0).expect("a step between them");
        assert!(d[0].abs() > 0.99, "across the step: {d:?}");
        assert!(
            (cut * d[0].signum() - 1.12).abs() < 0.2,
            "at the step: {cut}"
        );
        // One level top: no step.
        let level = cells((0.0, 2.25), (0.0, 2.7), 0.15, |x, y| 0.9 + noise(x, y));
        assert_eq!(height_step(&level, 0.15, 0.03, 0.0), None);
        // A lying coil of radius 0.8 along y: its flanks fall away all along.
        let coil = cells((-0.75, 0.75), (0.0, 1.8), 0.15, |x, _| {
            0.8 + (0.64 - x * x).sqrt()
        });
        assert_eq!(height_step(&coil, 0.15, 0.03, 0.0), None);
    }
}
