//! Grab bites into bulk material.
//!
//! Practice on grab unloaders: dig from the highest material inside the
//! hatch projection, keep clear of the coaming, work the corners later.
//! Here:
//! - the surface level a grab would land on is the mean material height in a
//!   window around each cell (integral images, so any window costs the same);
//! - a bite centre must keep the open grab (half its opening, plus the jaw
//!   and a clearance) inside the hatch opening, and sit on material;
//! - local maxima of the level are the candidates, plus centres on a grid
//!   half a grab opening apart: a peak at the edge of the allowed region is
//!   often a slope that rises on out of it, where a bite takes little;
//! - centres may lie closer to the view's edge than half a grab (a camera
//!   low over a high heap sees less than one footprint); the levels a whole
//!   grab in from the edge set the height ranking, and a jaw out of view is
//!   estimated from what is seen (see `bite`);
//! - a large unit segment shaped like part of a heap, with no usable pick,
//!   is bitten too (see `digs`);
//! - four yaws are tried per candidate and the one with the largest bite
//!   kept. The grab lands where a jaw first meets the material, sinks
//!   `finger_depth` and closes; the bite is the material above the jaw tips
//!   inside the open footprint (opening × jaw width), see `Bite`;
//! - the best-scoring bites at least one grab opening apart are returned.

use super::collision::JawBox;
use super::heightmap::Rect;
use super::score::{dig_confidence, GraspFeatures};
use super::segment::SegmentKind;
use super::{coverage, pixel_area, top_down_grasp, Context, Grasp, GraspKind, RejectCounts};
use crate::camera::CameraModel;
use nalgebra::Point3;

/// Yaws tried per bite, over 180°.
const DIG_YAWS: usize = 4;
/// Smallest share of material among the seen cells of the landing window.
const MIN_MATERIAL_SHARE: f64 = 0.7;
/// How far, in the height map's noise σ, a cell's top stands above the
/// material's surface: it is the highest of the points binned in the cell,
/// which the noise (and the slope across the cell) lift. Bites are measured
/// below the tops less this. On hold depth (seeds 11–40, the top bite of
/// each dig in full view) the judge's bite was 0.93 of the estimate at the
/// median and 0.84–1.00 from the 10th to the 90th percentile with the tops
/// as they are; 0.99 and 0.93–1.05 with 2σ off them.
const TOP_NOISE_SIGMAS: f64 = 2.0;

/// A unit segment this uneven (share of its cells within a layer of its
/// top) looks like a heap's flank seen in part. Unit loads' flat tops put
/// 0.64 or more of a large segment in its top layer in the hold protocols
/// (seeds 11 and 12, sensor depth); flanks of heaps 0.22–0.51.
const FLANK_TOP_SHARE: f64 = 0.6;
/// Least width across a heap-like segment, in grab openings: the open grab
/// lands on it, not on the floor beside it (heap flanks seen in part:
/// 0.76–2.0, seeds 11 and 12; rows of pipe bundles up to 0.6).
const FLANK_MIN_WIDTH: f64 = 0.7;
/// Least share of a heap-like segment's cells the sensor measured: a
/// monocular prediction rounds unit loads into heap-like shapes, and
/// digging into unit cargo is worse than a weak pick.
const FLANK_MIN_MEASURED: f64 = 0.5;
/// Below this, a pick is no real alternative to digging a heap-like segment.
const WEAK_PICK: f64 = 0.2;
/// Least material, as a share of a full bite (opening × jaw width × finger
/// depth), for a bite into a segment not classed bulk.
const FLANK_MIN_FILL: f64 = 0.5;

/// Plans bites for every bulk segment, and for unit segments that look like
/// part of a heap ([`heap_flank`]) when `flank_digs`; ids continue after the
/// unit objects'.
pub(crate) fn digs(
    ctx: &Context,
    picks: &[Grasp],
    flank_digs: bool,
    first_id: u32,
    rejected: &mut RejectCounts,
) -> Vec<Grasp> {
    let mut out = Vec::new();
    let mut next_id = first_id;
    let g = ctx.gripper;
    let full_bite = g.max_opening * g.jaw_width * g.finger_depth;
    for (si, s) in ctx.seg.segments.iter().enumerate() {
        let flank = flank_digs && heap_flank(ctx, si, s, picks);
        if s.kind != SegmentKind::Bulk && !flank {
            continue;
        }
        next_id += 1;
        let mut bites = segment_digs(ctx, si as u32, next_id, rejected);
        if flank {
            bites.retain(|b| {
                b.bite_volume_m3
                    .is_some_and(|v| v >= FLANK_MIN_FILL * full_bite)
            });
        }
        out.extend(bites);
    }
    out
}

/// Whether unit segment `si` is better bitten than picked: shaped like a
/// heap's flank (uneven, rising above the finger depth), wide enough to land
/// the open grab on, mostly measured by the sensor, and with no pick on it
/// worth the name. A camera seeing only part of a heap cannot tell it from
/// one uneven load by its shape, and a pick that will not hold is the worse
/// answer. Not used on a prediction alone (the caller's `flank_digs`).
fn heap_flank(ctx: &Context, si: usize, s: &super::segment::Segment, picks: &[Grasp]) -> bool {
    let g = ctx.gripper;
    let measured = || {
        s.cells
            .iter()
            .filter(|&&c| ctx.hm.measured[c as usize] > 0)
            .count() as f64
            >= FLANK_MIN_MEASURED * s.cells.len() as f64
    };
    let no_real_pick = || {
        picks
            .iter()
            .filter(|p| {
                let oi = p.object_id as usize;
                oi >= 1 && ctx.seg.objects.get(oi - 1).is_some_and(|o| o.segment == si)
            })
            .all(|p| p.confidence < WEAK_PICK)
    };
    s.kind == SegmentKind::Unit
        && s.area > g.max_opening * g.jaw_width
        && s.extent_minor > FLANK_MIN_WIDTH * g.max_opening
        && s.top_share < FLANK_TOP_SHARE
        && s.top > g.finger_depth
        && measured()
        && no_real_pick()
}

fn segment_digs(ctx: &Context, si: u32, id: u32, rejected: &mut RejectCounts) -> Vec<Grasp> {
    let hm = ctx.hm;
    let g = ctx.gripper;
    let p = &ctx.params;
    let (nx, ny, cell) = (hm.nx, hm.ny, hm.cell);
    let material = |k: usize| ctx.seg.label[k] == si && hm.known(k);
    // Integral images of material height and count.
    let w1 = nx + 1;
    let mut sum = vec![0f64; w1 * (ny + 1)];
    let mut cnt = vec![0u32; w1 * (ny + 1)];
    for j in 0..ny {
        let (mut row_s, mut row_c) = (0f64, 0u32);
        for i in 0..nx {
            let k = j * nx + i;
            if material(k) {
                row_s += hm.top[k] as f64;
                row_c += 1;
            }
            let q = (j + 1) * w1 + i + 1;
            sum[q] = sum[q - w1] + row_s;
            cnt[q] = cnt[q - w1] + row_c;
        }
    }
    // Known cells (material or not), for the share of the window seen.
    let mut seen_cnt = vec![0u32; w1 * (ny + 1)];
    for j in 0..ny {
        let mut row_c = 0u32;
        for i in 0..nx {
            if hm.known(j * nx + i) {
                row_c += 1;
            }
            let q = (j + 1) * w1 + i + 1;
            seen_cnt[q] = seen_cnt[q - w1] + row_c;
        }
    }
    let box_seen = |i0: usize, j0: usize, i1: usize, j1: usize| {
        let (a, b, c, d) = (j0 * w1 + i0, j0 * w1 + i1, j1 * w1 + i0, j1 * w1 + i1);
        ((), seen_cnt[d] + seen_cnt[a] - seen_cnt[b] - seen_cnt[c])
    };
    let box_of = |i0: usize, j0: usize, i1: usize, j1: usize| {
        // Cells [i0, i1) × [j0, j1).
        let a = j0 * w1 + i0;
        let b = j0 * w1 + i1;
        let c = j1 * w1 + i0;
        let d = j1 * w1 + i1;
        (
            sum[d] - sum[b] - sum[c] + sum[a],
            cnt[d] + cnt[a] - cnt[b] - cnt[c],
        )
    };
    let r = ((g.jaw_width.max(g.max_opening / 4.0) / cell).round() as usize).max(1);
    let margin = g.max_opening / 2.0 + g.jaw_thickness + p.clearance;
    // Centres may sit near the view's edge: a view smaller than the grab
    // (a camera low over a high heap) has no centre a whole footprint in from
    // it. Jaws over unseen ground are estimated in `bite`, and the unseen
    // share lowers the confidence. One cell keeps the peak test in the grid.
    let rm = 1;
    if nx <= 2 * rm || ny <= 2 * rm {
        return Vec::new();
    }
    // Cells a whole open grab in from the view's edge: the levels there
    // set the height ranking, which edge centres (seen in part) must not
    // stretch.
    let inner = (margin / cell).ceil() as usize;
    let interior =
        |i: usize, j: usize| i >= inner && j >= inner && i + inner < nx && j + inner < ny;
    // Landing level per cell whose centre keeps `hatch_margin` inside the hatch
    // (NaN elsewhere), and the levels of the interior cells (else the edge's).
    let landing_levels = |hatch_margin: f64| {
        let mut level = vec![f32::NAN; nx * ny];
        let mut levels: Vec<f32> = Vec::new();
        let mut edge_levels: Vec<f32> = Vec::new();
        for j in rm..ny - rm {
            for i in rm..nx - rm {
                let k = j * nx + i;
                if !material(k) {
                    continue;
                }
                let (x, y) = hm.centre(k);
                if let Some(ws) = ctx.ws {
                    let lo = [
                        ws.hatch_min[0] + hatch_margin,
                        ws.hatch_min[1] + hatch_margin,
                    ];
                    let hi = [
                        ws.hatch_max[0] - hatch_margin,
                        ws.hatch_max[1] - hatch_margin,
                    ];
                    if x < lo[0] || x > hi[0] || y < lo[1] || y > hi[1] {
                        continue;
                    }
                }
                let (i0, j0) = (i.saturating_sub(r), j.saturating_sub(r));
                let (i1, j1) = ((i + r + 1).min(nx), (j + r + 1).min(ny));
                let (s, c) = box_of(i0, j0, i1, j1);
                let (_, seen) = box_seen(i0, j0, i1, j1);
                let area = ((i1 - i0) * (j1 - j0)) as f64;
                // Mostly material among what was seen, and enough seen at all.
                if c == 0
                    || (c as f64) < MIN_MATERIAL_SHARE * seen as f64
                    || (seen as f64) < 0.3 * area
                {
                    continue;
                }
                let v = (s / c as f64) as f32;
                level[k] = v;
                if interior(i, j) {
                    levels.push(v);
                } else {
                    edge_levels.push(v);
                }
            }
        }
        if levels.is_empty() {
            levels = edge_levels;
        }
        (level, levels)
    };
    let (mut level, mut levels) = landing_levels(margin);
    // Nothing in view keeps the open grab clear of the coaming whatever its yaw
    // (a camera low over a heap near the hatch's edge). A grab closing along
    // that edge keeps only half its jaw width towards it, so centres nearer
    // the edge are tried, each yaw kept only while its footprint keeps the
    // clearance inside the opening (`bite`). Only then: on hold depth (seeds
    // 11-16) such centres near the coaming, added beside the others, took
    // less than their estimate (a slope rising on out of the opening).
    let mut min_reach = 0.0;
    let narrow = g.jaw_width / 2.0 + p.clearance;
    if levels.is_empty() && narrow < margin {
        (level, levels) = landing_levels(narrow);
        min_reach = p.clearance;
    }
    if levels.is_empty() {
        rejected.outside_workspace += 1;
        return Vec::new();
    }
    let hi_level = levels.iter().copied().fold(f32::MIN, f32::max) as f64;
    let q = levels.len() / 20;
    let (_, lo, _) = levels.select_nth_unstable_by(q, |a, b| a.total_cmp(b));
    let lo_level = *lo as f64;
    // Local maxima of the level, highest first.
    let mut peaks: Vec<(f32, usize)> = Vec::new();
    for j in rm..ny - rm {
        for i in rm..nx - rm {
            let k = j * nx + i;
            let v = level[k];
            if v.is_nan() {
                continue;
            }
            let inside = interior(i, j);
            let is_max = [
                k - nx - 1,
                k - nx,
                k - nx + 1,
                k - 1,
                k + 1,
                k + nx - 1,
                k + nx,
                k + nx + 1,
            ]
            .iter()
            // Interior and edge centres are peaks among their own kind: a
            // rise into the part-seen edge does not hide an interior peak.
            .filter(|&&q| interior(q % nx, q / nx) == inside)
            .all(|&q| level[q].is_nan() || level[q] < v || (level[q] == v && q > k));
            if is_max {
                peaks.push((v, k));
            }
        }
    }
    // Highest first: among bites of equal confidence the higher peak wins.
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    // Grid centres, half an opening apart, after the peaks.
    let step = ((g.max_opening / 2.0 / cell).round() as usize).max(1);
    // The lattice runs through the interior's corner and on into the edge.
    let first = (rm..=rm + step)
        .find(|a| a % step == inner % step)
        .unwrap_or(rm);
    let grid = (first..ny - rm)
        .step_by(step)
        .flat_map(|j| (first..nx - rm).step_by(step).map(move |i| j * nx + i))
        .filter(|&k| !level[k].is_nan())
        .map(|k| (level[k], k));
    let wanted = ctx.max_grasps.clamp(1, 8);
    // Every candidate is tried; the best bites, one grab opening apart, are kept.
    let mut bites: Vec<Grasp> = peaks
        .into_iter()
        .chain(grid)
        .filter_map(|(v, k)| {
            let (x, y) = hm.centre(k);
            bite(ctx, [x, y], v as f64, (lo_level, hi_level), id, min_reach)
        })
        .collect();
    bites.sort_by(|a, b| b.confidence.total_cmp(&a.confidence));
    let mut out: Vec<Grasp> = Vec::new();
    for gr in bites {
        if out.len() >= wanted {
            break;
        }
        let (x, y) = (gr.position[0], gr.position[1]);
        if out
            .iter()
            .all(|o| (o.position[0] - x).hypot(o.position[1] - y) >= g.max_opening)
        {
            out.push(gr);
        }
    }
    out
}

/// Known heights under a jaw's footprint, if at least half its cells are known.
#[derive(Debug, Clone, Copy)]
struct JawGround {
    /// Mean cell top.
    mean: f64,
    /// Highest cell top: where the jaw first meets the material.
    max: f64,
}

fn jaw_ground(hm: &super::heightmap::HeightMap, r: &Rect) -> Option<JawGround> {
    let (mut n, mut known, mut sum, mut max) = (0u32, 0u32, 0f64, f64::MIN);
    hm.for_cells_in(r, |c| {
        n += 1;
        if hm.known(c) {
            known += 1;
            sum += hm.top[c] as f64;
            max = max.max(hm.top[c] as f64);
        }
    });
    (known > 0 && 2 * known >= n).then(|| JawGround {
        mean: sum / known as f64,
        max,
    })
}

/// Highest known cell on the way to the jaw on `side` (±1 along `axis`):
/// the outer half of the open footprint's half on that side. Where the jaw
/// itself is out of view, the seen material rising towards it is the least
/// it lands on (a slope climbing on out of the view).
fn approach_max(
    hm: &super::heightmap::HeightMap,
    centre: [f64; 2],
    axis: [f64; 2],
    side: f64,
    half_open: f64,
    half_t: f64,
) -> f64 {
    let rect = Rect {
        centre,
        axis: [side * axis[0], side * axis[1]],
        s_range: (half_open / 2.0, half_open),
        t_range: (-half_t, half_t),
    };
    let mut max = f64::MIN;
    hm.for_cells_in(&rect, |c| {
        if hm.known(c) {
            max = max.max(hm.top[c] as f64);
        }
    });
    max
}

/// One yaw's bite: the open grab is lowered until a jaw rests on the
/// material (the higher of the two jaw footprints' mean levels), its jaws
/// sink `finger_depth` and close; the bite is the material above the jaw
/// tips inside the open footprint. On a peak this takes the whole crest,
/// on a slope the uphill jaw sets the depth.
struct Bite {
    /// Share of the jaws' footprints outside the image (see [`out_of_view`]).
    out_of_view: f64,
    /// Material above the jaw tips inside the open footprint, m³.
    volume: f64,
    /// Closing axis of this yaw.
    axis: [f64; 2],
    /// Jaw tips' height after sinking in.
    z_tip: f64,
    /// Clearance of the open jaws inside the hatch, m.
    reach: f64,
    /// Share of the footprint with no depth.
    unknown: f64,
    /// Share of the footprint covered by measured points.
    valid: f64,
}

/// The best of [`DIG_YAWS`] bites at `centre`; `level` is the landing level there.
/// A yaw whose open footprint keeps less than `min_reach` inside the hatch is skipped.
fn bite(
    ctx: &Context,
    centre: [f64; 2],
    level: f64,
    range: (f64, f64),
    id: u32,
    min_reach: f64,
) -> Option<Grasp> {
    let hm = ctx.hm;
    let g = ctx.gripper;
    let p = &ctx.params;
    let (mo, jw, jt, fd) = (g.max_opening, g.jaw_width, g.jaw_thickness, g.finger_depth);
    let pix = pixel_area(ctx.camera, [centre[0], centre[1], level]);
    let half_t = (jw / 2.0).max(hm.cell / 2.0);
    let top_bias = TOP_NOISE_SIGMAS * p.sigma;
    let mut best: Option<Bite> = None;
    for k in 0..DIG_YAWS {
        let a = k as f64 * std::f64::consts::PI / DIG_YAWS as f64;
        let axis = [a.cos(), a.sin()];
        let jaws = JawBox::pair(
            centre,
            axis,
            mo / 2.0,
            jt.max(hm.cell),
            jw,
            level - fd,
            level,
        );
        let reach = match ctx.ws {
            Some(ws) => jaws
                .iter()
                .map(|j| j.workspace_clearance(ws))
                .fold(f64::INFINITY, f64::min),
            None => f64::INFINITY,
        };
        if reach < min_reach {
            continue;
        }
        // Where the jaws land sets the bite. A jaw over unseen material
        // (behind a cone, in a sensor hole) gives no height; the other jaw
        // then decides, and the unseen share lowers the confidence. Material
        // stands no steeper than its angle of repose (< 45°), so a jaw
        // footprint far below the centre's level is a hole in the data.
        // A jaw comes to rest on the highest material under it, not on its
        // mean: lumps and ridges stop it early. The highest cell, less the
        // noise a maximum of many cells gathers.
        let rest = |j: JawGround| (j.max - 2.0 * p.sigma).max(j.mean);
        let seen = match (jaw_ground(hm, &jaws[0].rect), jaw_ground(hm, &jaws[1].rect)) {
            (Some(a), Some(b)) => rest(a).max(rest(b)),
            // One jaw over unseen ground (outside the view, behind a cone, a
            // sensor hole): the surface is taken to go on as it does through
            // the centre, i.e. the seen jaw mirrored through the centre's
            // level. On a peak that is the seen height; on a slope it is the
            // uphill side, which lands the grab early and shrinks the bite.
            // Trusting the seen jaw alone would sink a grab straddling a
            // slope that runs out of view by the whole slope's rise. Nor
            // does it land below the highest material seen on the way to the
            // unseen jaw: a slope still climbing where the view ends.
            (Some(a), None) => rest(a)
                .max(2.0 * level - a.mean)
                .max(approach_max(hm, centre, axis, -1.0, mo / 2.0, half_t) - 2.0 * p.sigma),
            (None, Some(b)) => rest(b)
                .max(2.0 * level - b.mean)
                .max(approach_max(hm, centre, axis, 1.0, mo / 2.0, half_t) - 2.0 * p.sigma),
            (None, None) => continue,
        };
        let landing = seen.max(level - mo / 2.0);
        // Less material than half a bite over the tank top is clean-up work
        // (bulldozer or sweeping), not a grab bite.
        let floor_here = ctx.floor.z_at(centre[0], centre[1]);
        if landing - floor_here < 0.5 * fd {
            continue;
        }

        // The jaws sink into the material, never into the tank top.
        let z_tip = (landing - fd).max(floor_here + p.z_clearance);
        let rect = Rect {
            centre,
            axis,
            s_range: (-mo / 2.0, mo / 2.0),
            t_range: (-half_t, half_t),
        };
        let (mut n, mut known, mut measured, mut above) = (0u32, 0u32, 0u32, 0f64);
        hm.for_cells_in(&rect, |c| {
            n += 1;
            if hm.known(c) {
                known += 1;
                above += (hm.top[c] as f64 - top_bias - z_tip).max(0.0);
            }
            measured += hm.measured[c] as u32;
        });
        if known == 0 {
            continue;
        }
        // Mean depth of material above the jaw tips times the true footprint area.
        let volume = above / known as f64 * mo * jw;
        if best.as_ref().is_none_or(|b| volume > b.volume) {
            best = Some(Bite {
                out_of_view: out_of_view(ctx.camera, &jaws, level),
                volume,
                axis,
                z_tip,
                reach,
                unknown: 1.0 - known as f64 / n as f64,
                valid: coverage(measured, n as f64 * hm.cell * hm.cell, pix),
            });
        }
    }
    let b = best?;
    let (volume, axis, reach, unknown_share, valid_share) =
        (b.volume, b.axis, b.reach, b.unknown, b.valid);
    let (lo, hi) = range;
    let floor_here = ctx.floor.z_at(centre[0], centre[1]);
    let features = GraspFeatures {
        noise_sigma: p.sigma,
        valid_share,
        unknown_share,
        clearance_tested: p.clearance,
        reach_margin: reach.min(99.0),
        grip_depth: fd,
        depth_ratio: 1.0,
        width_ratio: 1.0,
        height: level - floor_here,
        width_cells: mo / hm.cell,
        fill_ratio: (volume / (mo * jw * fd)).min(1.0),
        edge_rim: b.out_of_view,
        height_rank: if hi > lo {
            ((level - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            1.0
        },
        capacity_fill: g.capacity_m3.map_or(0.0, |c| volume / (0.5 * c)),
        ..Default::default()
    };
    let confidence = dig_confidence(&features);
    Some(top_down_grasp(
        GraspKind::Dig,
        [centre[0], centre[1], b.z_tip + fd / 2.0],
        axis,
        mo,
        confidence,
        id,
        features,
        Some(volume),
        ctx.camera,
    ))
}

/// Share of the jaws' footprints, at height `z`, that the camera does not
/// see (outside the image or behind it). A jaw out of view lands on material
/// nobody measured: on hold depth (seeds 11–18) the grab's true landing was
/// out of view in 9 of the 16 bites that took less than half the capacity,
/// their estimates 1.6–7.5 times the truth (a heap rising on out of the view).
fn out_of_view(camera: &CameraModel, jaws: &[JawBox; 2], z: f64) -> f64 {
    // 3 × 5 points over each jaw: corners, edge midpoints and the centre line.
    const S: usize = 3;
    const T: usize = 5;
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut out = 0;
    for j in jaws {
        let r = &j.rect;
        for a in 0..S {
            let s = r.s_range.0 + (r.s_range.1 - r.s_range.0) * a as f64 / (S - 1) as f64;
            for b in 0..T {
                let t = r.t_range.0 + (r.t_range.1 - r.t_range.0) * b as f64 / (T - 1) as f64;
                let [x, y] = r.at(s, t);
                let p = Point3::new(x, y, z);
                let seen = camera
                    .world_to_pixel(&p)
                    .is_some_and(|(u, v, _)| u >= -0.5 && v >= -0.5 && u < w - 0.5 && v < h - 0.5);
                out += usize::from(!seen);
            }
        }
    }
    out as f64 / (2 * S * T) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::RigidTransform;
    use nalgebra::{Matrix3, Vector3};

    #[test]
    fn jaws_beyond_the_image_edge_count_as_out_of_view() {
        // Looking straight down from 20 m: the view spans ±16 m × ±12 m on z = 0.
        let camera = CameraModel {
            width: 320,
            height: 240,
            fx: 200.0,
            fy: 200.0,
            cx: 159.5,
            cy: 119.5,
            camera_to_world: RigidTransform::from_parts(
                &Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
                &Vector3::new(0.0, 0.0, 20.0),
            ),
        };
        let jaws = |x: f64| JawBox::pair([x, 0.0], [1.0, 0.0], 2.5, 0.3, 2.5, 0.0, 1.0);
        assert_eq!(out_of_view(&camera, &jaws(0.0), 0.0), 0.0);
        // Centred 14 m out, the +x jaw (16.5–16.8 m) is beyond the edge, the other is not.
        assert_eq!(out_of_view(&camera, &jaws(14.0), 0.0), 0.5);
        assert_eq!(out_of_view(&camera, &jaws(30.0), 0.0), 1.0);
        // Higher up the view is narrower: at 10 m it spans ±8 m.
        assert_eq!(out_of_view(&camera, &jaws(7.0), 10.0), 0.5);
    }
}
