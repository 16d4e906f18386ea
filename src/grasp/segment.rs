//! Segmentation of the height map into what can be grasped.
//!
//! 1. Foreground: cells standing clear of the floor plane by more than the
//!    noise allows, alone or together with a 2×2 block around them (small
//!    loads only a few σ tall).
//! 2. Segments: 8-connected components of the foreground, where neighbours
//!    join only if their heights differ by less than a step threshold; a
//!    stack's tiers and touching loads of different height fall apart here.
//! 3. Each segment is classed as unit cargo, bulk material (large, or
//!    heap-shaped: little of it near its top) or structure (a large tilted
//!    plane: hopper side-tank slopes the workspace box does not describe).
//!    A view that is mostly foreground over a large area, or nearly all
//!    foreground over a close one, is bulk as a whole: its segments are
//!    merged into one material segment.
//! 4. Unit segments are peeled from the top: the highest free cell seeds an
//!    object whose top layer is every connected cell within `layer_depth`
//!    of it (what the jaws can reach); a seed touching an existing object is
//!    that object's flank and is walked downhill and claimed for it, so only
//!    separate maxima (a second load beside the first) become new objects.
//! 5. A top layer that narrows to a neck of a cell or two is split there
//!    (`split_at_necks`): loads of one height side by side across a narrow
//!    gap, which noise and the loads' flanks bridge in places, would
//!    otherwise be one object whose centre lies in the gap. Halves of one
//!    long load, meeting end to end, are joined again.
//! 6. A top layer standing on a lower part all round, centred on it (a
//!    knob on its body, which the step segments apart), gets that part as
//!    its flank (`mark_shoulders`).

use super::fit::Moments;
use super::heightmap::{HeightMap, UNKNOWN};

/// Label of a cell or point that belongs to nothing.
pub const NONE: u32 = u32::MAX;
/// Marks an owner entry as an object's flank rather than its top layer.
const FLANK: u32 = 1 << 31;
/// Marks a top-layer cell while [`split_at_necks`] shares the layer out.
const PENDING: u32 = FLANK - 1;
/// Least thickness (area over length, in cells) of an eroded top layer's
/// component for it to count as a load of its own in [`split_at_necks`].
const MIN_CORE_THICKNESS_CELLS: f64 = 1.5;
/// Largest share of two parts' facing width along which they may meet and
/// still be two loads, in [`split_at_necks`].
const MAX_NECK_SHARE: f64 = 0.5;

/// Parts each this many times longer along the line joining them than they
/// are wide across it, ...
const END_TO_END_ELONGATION: f64 = 1.5;
/// ... and of widths within this ratio, are one long load narrowed in the
/// middle, not two loads side by side.
const END_TO_END_WIDTH_RATIO: f64 = 1.5;

/// Thresholds the segmentation works with, all in metres.
#[derive(Debug, Clone, Copy)]
pub struct SegmentParams {
    /// Height above the floor plane a cell needs to be foreground.
    pub min_height: f32,
    /// Height a cell and the 2×2 block around it need to be foreground
    /// together: the noise part of `min_height` halved (a block's mean has
    /// half the noise), the rest kept (smooth depth errors do not average out).
    pub min_block_height: f32,
    /// Largest height step between neighbours of one segment.
    pub max_step: f32,
    /// Smallest segment or object, in cells (noise specks are smaller).
    pub min_cells: usize,
    /// Depth of an object's top layer below its highest cell.
    pub layer_depth: f32,
    /// Height noise σ, for the downhill walk's tolerance and planarity tests.
    pub sigma: f32,
    /// The gripper's widest opening: the scale separating loads from bulk.
    pub max_opening: f64,
    /// The depth is a prediction alone: bulk only where material fills the
    /// view (see [`PREDICTED_BULK_SHARE`]).
    pub prediction_only: bool,
    /// The tool digs (`Some(true)`: all material is bulk), picks
    /// (`Some(false)`: nothing is bulk), or the scene decides (`None`); see
    /// [`super::GripperKind::digs`].
    pub tool_digs: Option<bool>,
}

/// What a segment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SegmentKind {
    /// Unit loads: picked with the jaws.
    Unit,
    /// Bulk material: dug with the grab.
    Bulk,
    /// Fixed structure (a sloping tank side): neither.
    Structure,
}

/// A connected part of the foreground.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Unit, bulk or structure.
    pub kind: SegmentKind,
    /// Cell indices.
    pub cells: Vec<u32>,
    /// Footprint area, m².
    pub area: f64,
    /// Full extent along the major principal axis (√12·σ), metres.
    pub extent_major: f64,
    /// Full extent along the minor principal axis, metres: loads are narrower than bulk.
    pub extent_minor: f64,
    /// Tilt of a plane through all its cells, radians.
    pub tilt: f64,
    /// RMS residual of that plane, metres: hopper slopes are planar, heaps are not.
    pub plane_rms: f64,
    /// Share of the segment's cells within `layer_depth` of its top.
    pub top_share: f64,
    /// Robust top (99th percentile of its cells), metres above the floor plane.
    pub top: f64,
}

/// A graspable object: the top layer of a unit segment.
#[derive(Debug, Clone)]
pub struct Object {
    /// Index of its segment in [`Segmentation::segments`].
    pub segment: usize,
    /// Cells of the top layer.
    pub cells: Vec<u32>,
    /// Height above the floor of the seed (highest) cell.
    pub peak_h: f32,
    /// Lower bound of the layer: points below it are not on the top.
    pub cut_h: f32,
    /// Robust top height (90th percentile of the layer), above the floor.
    pub top_h: f32,
    /// Share of the layer's rim bordering something higher: how much of the
    /// object may lie hidden under a neighbour or another load.
    pub hidden_rim: f64,
    /// Cells of its flank: the same segment below the top layer, walked
    /// downhill from it. A round load (a lying coil, a sack) is widest there.
    pub flank: Vec<u32>,
    /// The top layer stands on a lower part of its load all round, centred
    /// on it (see [`mark_shoulders`]): a knob on its body, as a calibration
    /// weight's. That part's layers are in `flank`, and the jaws may open
    /// past the top for them.
    pub shouldered: bool,
}

/// Least share of a top layer's rim cells whose seen neighbours all lie a
/// step down on foreground (not the floor) for the layer to count as
/// standing on a shoulder of its load. A load stacked on a like one (sacks,
/// crates) overhangs or shares an edge and borders the floor or a gap on at
/// least one side.
const SHOULDER_SHARE: f64 = 0.8;

/// The result of segmenting one height map.
#[derive(Debug, Clone, Default)]
pub struct Segmentation {
    /// Segment index per cell, [`NONE`] for background.
    pub label: Vec<u32>,
    /// Segments that passed the size filter.
    pub segments: Vec<Segment>,
    /// Top layers of the unit segments.
    pub objects: Vec<Object>,
    /// Object index per cell of a top layer, [`NONE`] elsewhere.
    pub object_of_cell: Vec<u32>,
    /// Foreground cells over observed cells: near 1 when the view is all material.
    pub foreground_share: f64,
    /// Foreground area, m².
    pub foreground_area: f64,
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let p = parent[parent[a as usize] as usize];
        parent[a as usize] = p;
        a = p;
    }
    a
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // The smaller index as root keeps labels deterministic.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

/// The 8 neighbours of cell `k` inside the grid.
fn neighbours(hm: &HeightMap, k: usize) -> impl Iterator<Item = usize> {
    let (nx, ny) = (hm.nx as isize, hm.ny as isize);
    let (i, j) = ((k % hm.nx) as isize, (k / hm.nx) as isize);
    (-1isize..=1)
        .flat_map(move |dj| (-1isize..=1).map(move |di| (di, dj)))
        .filter(|&(di, dj)| di != 0 || dj != 0)
        .filter_map(move |(di, dj)| {
            let (a, b) = (i + di, j + dj);
            (a >= 0 && b >= 0 && a < nx && b < ny).then_some((b * nx + a) as usize)
        })
}

/// Splits a top layer where it narrows to a neck at most two cells wide: two
/// loads side by side (sacks, drums, bales) across a gap of a cell or two,
/// which the sensor's noise and the loads' own flanks bridge here and there.
///
/// The layer is eroded by one cell: a cell stays if each of its four edge
/// neighbours is seen and foreground (in any segment: a noisy cell the layer
/// left out is no edge, a gap's floor or an unseen cell is). Each eroded component
/// of at least `min_cells` that is thick too ([`MIN_CORE_THICKNESS_CELLS`])
/// is a load's core, and every cell of the layer goes to the core it is
/// nearest to by a walk inside the layer. [`rejoin_wide_necks`] then undoes
/// splits that do not look like two loads. The parts take ids `first_id`,
/// `first_id + 1`, … in `owner`.
fn split_at_necks(
    hm: &HeightMap,
    h: &[f32],
    label: &[u32],
    cells: Vec<u32>,
    owner: &mut [u32],
    first_id: u32,
    min_cells: usize,
) -> Vec<Vec<u32>> {
    let nx = hm.nx;
    let core: Vec<u32> = cells
        .iter()
        .copied()
        .filter(|&c| {
            let c = c as usize;
            let (i, j) = (c % nx, c / nx);
            i > 0
                && j > 0
                && i + 1 < nx
                && j + 1 < hm.ny
                && [c - 1, c + 1, c - nx, c + nx]
                    .iter()
                    .all(|&q| label[q] != NONE && h[q] != UNKNOWN)
        })
        .collect();
    // Label the cores' 8-connected components; `part` holds the component of
    // each core cell (NONE until labelled), indexed through a local map.
    let mut part: std::collections::HashMap<u32, u32> = core.iter().map(|&c| (c, NONE)).collect();
    let mut comps: Vec<Vec<u32>> = Vec::new();
    let mut stack = Vec::new();
    for &c in &core {
        if part[&c] != NONE {
            continue;
        }
        let ci = comps.len() as u32;
        let mut comp = vec![c];
        part.insert(c, ci);
        stack.push(c);
        while let Some(x) = stack.pop() {
            for q in neighbours(hm, x as usize) {
                if part.get(&(q as u32)) == Some(&NONE) {
                    part.insert(q as u32, ci);
                    comp.push(q as u32);
                    stack.push(q as u32);
                }
            }
        }
        comps.push(comp);
    }
    // A core must have a body: thick as well as large. One long load (a pipe
    // bundle a few cells wide) or a ring (a coil's top seen eye to sky) erodes
    // to a thread that breaks into pieces about a cell thick.
    let big: Vec<&Vec<u32>> = comps
        .iter()
        .filter(|c| c.len() >= min_cells && is_thick(hm, c))
        .collect();
    if big.len() < 2 {
        return vec![cells];
    }
    // Grow the cores through the layer, breadth first, all at once.
    for &c in &cells {
        owner[c as usize] = PENDING;
    }
    let mut parts: Vec<Vec<u32>> = vec![Vec::new(); big.len()];
    let mut queue = std::collections::VecDeque::new();
    for (pi, comp) in big.iter().enumerate() {
        for &c in comp.iter() {
            owner[c as usize] = first_id + pi as u32;
            parts[pi].push(c);
            queue.push_back(c);
        }
    }
    while let Some(c) = queue.pop_front() {
        let id = owner[c as usize];
        for q in neighbours(hm, c as usize) {
            if owner[q] == PENDING {
                owner[q] = id;
                parts[(id - first_id) as usize].push(q as u32);
                queue.push_back(q as u32);
            }
        }
    }
    // Cells no core reached (a speck joined only through a small core's
    // cells): the first part keeps them.
    for &c in &cells {
        if owner[c as usize] == PENDING {
            owner[c as usize] = first_id;
            parts[0].push(c);
        }
    }
    rejoin_wide_necks(hm, parts, owner, first_id)
}

/// A layer's robust top: the 90th percentile of its cells' heights `h`
/// (`cells` not empty).
pub(crate) fn top_height(h: &[f32], cells: &[u32]) -> f32 {
    let mut hs: Vec<f32> = cells.iter().map(|&c| h[c as usize]).collect();
    let q = ((hs.len() * 9) / 10).min(hs.len() - 1);
    let (_, top, _) = hs.select_nth_unstable_by(q, |a, b| a.total_cmp(b));
    *top
}

/// Whether a set of cells has a body: its area over its length is at least
/// [`MIN_CORE_THICKNESS_CELLS`].
pub(crate) fn is_thick(hm: &HeightMap, comp: &[u32]) -> bool {
    let Some(&first) = comp.first() else {
        return false;
    };
    let (x0, y0) = hm.centre(first as usize);
    let mut m = Moments::with_origin([x0, y0, 0.0]);
    for &c in comp {
        let (x, y) = hm.centre(c as usize);
        m.add(x, y, 0.0);
    }
    let length = m.axes().map_or(0.0, |a| (12.0 * a.var_major).sqrt()) + hm.cell;
    comp.len() as f64 * hm.cell / length >= MIN_CORE_THICKNESS_CELLS
}

/// Joins parts of a split layer again where they meet along more than
/// [`MAX_NECK_SHARE`] of their facing width: one load narrowing a little (a
/// long bundle seen at a slant), not two loads bridged in a few places. Parts
/// that meet end to end, each long along the line joining them and about as
/// wide as the other ([`END_TO_END_ELONGATION`], [`END_TO_END_WIDTH_RATIO`]),
/// are joined too, however thin the neck: a pipe bundle 8 m long whose top
/// thins to a cell in the middle (a seam between its pipes under the noise)
/// split in two, and the jaws closed on one half's centre, 2 m off the
/// bundle's (hold seed 11). Loads stowed side by side lie across the line
/// joining them. Joining these fixed 7 and broke none of the 4500 hold
/// attempts of seeds 11–13 in rgbd and depth, both splits.
fn rejoin_wide_necks(
    hm: &HeightMap,
    parts: Vec<Vec<u32>>,
    owner: &mut [u32],
    first_id: u32,
) -> Vec<Vec<u32>> {
    let n = parts.len();
    let centroid = |p: &Vec<u32>| {
        let s = p.iter().fold([0.0, 0.0], |a, &c| {
            let (x, y) = hm.centre(c as usize);
            [a[0] + x, a[1] + y]
        });
        [s[0] / p.len() as f64, s[1] / p.len() as f64]
    };
    let centres: Vec<[f64; 2]> = parts.iter().map(centroid).collect();
    // Each part must be solid about its centre, where the jaws will close: a
    // ring (a coil's top, eye to sky) breaks into arcs whose centres lie near
    // or off their rims. Then the layer stays whole.
    let solid_centre = |pi: usize| {
        let [x, y] = centres[pi];
        hm.cell_of(x, y).is_some_and(|c| {
            let (i, j) = (c % hm.nx, c / hm.nx);
            i > 0
                && j > 0
                && i + 1 < hm.nx
                && j + 1 < hm.ny
                && [c, c - 1, c + 1, c - hm.nx, c + hm.nx]
                    .iter()
                    .all(|&q| owner[q] == first_id + pi as u32)
        })
    };
    if !(0..n).all(solid_centre) {
        let whole: Vec<u32> = parts.into_iter().flatten().collect();
        for &c in &whole {
            owner[c as usize] = first_id;
        }
        return vec![whole];
    }
    // Cells of part a touching part b, per ordered pair.
    let mut touching = vec![0usize; n * n];
    for (a, p) in parts.iter().enumerate() {
        for &c in p {
            let mut seen = vec![false; n];
            for q in neighbours(hm, c as usize) {
                let b = owner[q].wrapping_sub(first_id) as usize;
                if b < n && b != a && !seen[b] {
                    seen[b] = true;
                    touching[a * n + b] += 1;
                }
            }
        }
    }
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], i: usize) -> usize {
        let mut i = i;
        while root[i] != i {
            root[i] = root[root[i]];
            i = root[i];
        }
        i
    }
    for a in 0..n {
        for b in a + 1..n {
            let neck = touching[a * n + b].max(touching[b * n + a]);
            if neck == 0 {
                continue;
            }
            let d = [centres[b][0] - centres[a][0], centres[b][1] - centres[a][1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
            let perp = [-d[1] / len, d[0] / len];
            let extent = |i: usize, dir: [f64; 2]| {
                let (lo, hi) = parts[i].iter().fold((f64::MAX, f64::MIN), |(lo, hi), &c| {
                    let (x, y) = hm.centre(c as usize);
                    let s = x * dir[0] + y * dir[1];
                    (lo.min(s), hi.max(s))
                });
                hi - lo + hm.cell
            };
            let along = [d[0] / len, d[1] / len];
            let across = [extent(a, perp), extent(b, perp)];
            let facing = across[0].min(across[1]);
            let wide_neck = neck as f64 * hm.cell > MAX_NECK_SHARE * facing;
            let end_to_end = || {
                across[0].max(across[1]) <= END_TO_END_WIDTH_RATIO * facing
                    && [a, b]
                        .iter()
                        .zip(across)
                        .all(|(&i, w)| extent(i, along) >= END_TO_END_ELONGATION * w)
            };
            if wide_neck || end_to_end() {
                let (ra, rb) = (find(&mut root, a), find(&mut root, b));
                root[rb] = ra;
            }
        }
    }
    let mut merged: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (i, p) in parts.into_iter().enumerate() {
        let r = find(&mut root, i);
        merged[r].extend(p);
    }
    let merged: Vec<Vec<u32>> = merged.into_iter().filter(|p| !p.is_empty()).collect();
    for (pi, p) in merged.iter().enumerate() {
        for &c in p {
            owner[c as usize] = first_id + pi as u32;
        }
    }
    merged
}

/// Cells standing clear of the floor: above `min_height` (3σ), or above
/// `min_block_height` (1.5σ) where one of the four 2×2 blocks holding the cell
/// averages above it too (3σ of a 2×2 mean). A load a few σ tall that covers
/// only a few cells (a nut on a bench seen from 2 m) rarely clears 3σ in
/// every cell, but its cells together do; bare floor seldom passes both.
fn foreground(hm: &HeightMap, h: &[f32], min_height: f32, min_block_height: f32) -> Vec<bool> {
    let half = min_block_height.min(min_height);
    let (nx, ny) = (hm.nx, hm.ny);
    let at = |i: usize, j: usize| h[j * nx + i];
    let block_mean = |i: usize, j: usize| -> Option<f32> {
        let v = [at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)];
        v.iter()
            .all(|&x| x != UNKNOWN)
            .then(|| v.iter().sum::<f32>() / 4.0)
    };
    (0..h.len())
        .map(|k| {
            let v = h[k];
            if v > min_height {
                return true;
            }
            if v.is_nan() || v <= half {
                return false;
            }
            let (i, j) = (k % nx, k / nx);
            let is = i.saturating_sub(1)..=i.min(nx.saturating_sub(2));
            is.flat_map(|a| {
                (j.saturating_sub(1)..=j.min(ny.saturating_sub(2))).map(move |b| (a, b))
            })
            .any(|(a, b)| block_mean(a, b).is_some_and(|m| m > half))
        })
        .collect()
}

/// Foreground share above which a close view (a grab's footprint or two of
/// material) is bulk as a whole. In the hold protocols' unit-cargo views it
/// stays below 0.8 (seeds 11 and 12); heaps seen close fill 0.89–1.0.
const CLOSE_BULK_SHARE: f64 = 0.85;

/// On a prediction alone, bulk needs material over this share of the view,
/// and no single segment is bulk by its shape. The prediction rounds unit
/// loads into mounds and misplaces the floor under them: on hold rgb (seed
/// 11) 48 of 360 unit-cargo attempts were dug, 35 of them at foreground shares
/// of 0.2–0.86 (or as one wide, flat segment), while every heap's view but one
/// (a view the prediction left empty) had a share of at least 0.93.
pub const PREDICTED_BULK_SHARE: f64 = 0.9;

/// Segments the map; `h` holds each cell's height above the floor plane.
pub fn segment(hm: &HeightMap, h: &[f32], p: &SegmentParams) -> Segmentation {
    let n = hm.len();
    let fg = foreground(hm, h, p.min_height, p.min_block_height);
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let nx = hm.nx;
    for k in 0..n {
        if !fg[k] {
            continue;
        }
        let i = k % nx;
        let mut join = |q: usize| {
            if fg[q] && (h[k] - h[q]).abs() < p.max_step {
                union(&mut parent, k as u32, q as u32);
            }
        };
        if i + 1 < nx {
            join(k + 1);
        }
        if k + nx < n {
            join(k + nx);
            if i > 0 {
                join(k + nx - 1);
            }
            if i + 1 < nx {
                join(k + nx + 1);
            }
        }
    }
    // Components in order of their lowest cell index (deterministic ids).
    let mut label = vec![NONE; n];
    let mut root_to_seg: Vec<u32> = vec![NONE; n];
    let mut groups: Vec<Vec<u32>> = Vec::new();
    for (k, _) in fg.iter().enumerate().filter(|(_, &f)| f) {
        let r = find(&mut parent, k as u32) as usize;
        if root_to_seg[r] == NONE {
            root_to_seg[r] = groups.len() as u32;
            groups.push(Vec::new());
        }
        groups[root_to_seg[r] as usize].push(k as u32);
    }
    let mut segments: Vec<Segment> = groups
        .into_iter()
        .filter(|cells| cells.len() >= p.min_cells)
        .map(|cells| describe(hm, h, cells, p))
        .collect();
    // A view that is mostly material is bulk cargo as a whole, however its
    // surface fell apart into segments (sensor holes on dark ore, creases).
    // Structure (hopper slopes) counts neither way.
    let structure_cells: usize = segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Structure)
        .map(|s| s.cells.len())
        .sum();
    let fg_cells: usize = segments.iter().map(|s| s.cells.len()).sum::<usize>() - structure_cells;
    let observed = (0..n)
        .filter(|&k| hm.known(k))
        .count()
        .saturating_sub(structure_cells);
    let fg_area = fg_cells as f64 * hm.cell * hm.cell;
    let mo = p.max_opening;
    // Half material over a wide view, or nearly all material over a close one
    // (unit cargo always leaves floor in view between and around its loads).
    let share = fg_cells as f64 / observed.max(1) as f64;
    let whole_view_bulk = if let Some(digs) = p.tool_digs {
        digs
    } else if p.prediction_only {
        share > PREDICTED_BULK_SHARE && fg_area > 0.5 * mo * mo
    } else {
        (share > 0.5 && fg_area > 10.0 * mo * mo)
            || (share > CLOSE_BULK_SHARE && fg_area > 0.5 * mo * mo)
    };
    if observed > 0 && whole_view_bulk {
        let (structure, material): (Vec<Segment>, Vec<Segment>) = segments
            .into_iter()
            .partition(|s| s.kind == SegmentKind::Structure);
        segments = structure;
        let cells: Vec<u32> = material.into_iter().flat_map(|s| s.cells).collect();
        if !cells.is_empty() {
            let mut bulk = describe(hm, h, cells, p);
            bulk.kind = SegmentKind::Bulk;
            segments.push(bulk);
        }
    }
    for (id, s) in segments.iter().enumerate() {
        for &c in &s.cells {
            label[c as usize] = id as u32;
        }
    }
    let mut seg = Segmentation {
        label,
        segments,
        objects: Vec::new(),
        object_of_cell: vec![NONE; n],
        foreground_share: share,
        foreground_area: fg_area,
    };
    peel(hm, h, p, &mut seg);
    seg
}

/// Shape statistics and class of one component.
fn describe(hm: &HeightMap, h: &[f32], cells: Vec<u32>, p: &SegmentParams) -> Segment {
    let (x0, y0) = hm.centre(cells[0] as usize);
    let mut m = Moments::with_origin([x0, y0, h[cells[0] as usize] as f64]);
    let mut heights: Vec<f32> = Vec::with_capacity(cells.len());
    for &c in &cells {
        let (x, y) = hm.centre(c as usize);
        m.add(x, y, h[c as usize] as f64);
        heights.push(h[c as usize]);
    }
    let area = cells.len() as f64 * hm.cell * hm.cell;
    let (extent_major, extent_minor) = m
        .axes()
        .map(|a| ((12.0 * a.var_major).sqrt(), (12.0 * a.var_minor).sqrt()))
        .unwrap_or((hm.cell, hm.cell));
    let (tilt, plane_rms) = m.plane().map(|f| (f.tilt(), f.rms)).unwrap_or((0.0, 0.0));
    // Robust top: the 99th percentile, so one noisy cell does not set it.
    let q = heights.len() - 1 - (heights.len() / 100);
    let (_, top, _) = heights.select_nth_unstable_by(q, |a, b| a.total_cmp(b));
    let top = *top;
    let near_top = heights
        .iter()
        .filter(|&&v| v >= top - p.layer_depth)
        .count();
    let top_share = near_top as f64 / cells.len() as f64;
    let mo = p.max_opening;
    let sigma = p.sigma as f64;
    let kind = if area > 4.0 * mo * mo
        && tilt > 15f64.to_radians()
        && plane_rms < 3.0 * sigma + 0.02 * extent_minor
    {
        SegmentKind::Structure
    } else if !p.prediction_only
        && p.tool_digs.is_none()
        && ((extent_minor > 2.0 * mo && area > 6.0 * mo * mo)
            || (area > 2.0 * mo * mo && extent_minor > mo && top_share < 0.25))
    {
        SegmentKind::Bulk
    } else {
        SegmentKind::Unit
    };
    Segment {
        kind,
        cells,
        area,
        extent_major,
        extent_minor,
        tilt,
        plane_rms,
        top_share,
        top: top as f64,
    }
}

/// Splits unit segments into objects (top layers), see the module docs.
fn peel(hm: &HeightMap, h: &[f32], p: &SegmentParams, seg: &mut Segmentation) {
    let mut owner = vec![NONE; hm.len()];
    let mut stack: Vec<u32> = Vec::new();
    let downhill_tol = 2.0 * p.sigma + 1e-4;
    let label = &seg.label;
    let mut objects: Vec<Object> = Vec::new();
    for (si, s) in seg.segments.iter().enumerate() {
        if s.kind != SegmentKind::Unit {
            continue;
        }
        let mut order = s.cells.clone();
        order.sort_by(|a, b| h[*b as usize].total_cmp(&h[*a as usize]).then(a.cmp(b)));
        for &seed in &order {
            let seed = seed as usize;
            if owner[seed] != NONE {
                continue;
            }
            let hs = h[seed];
            let cut = hs - p.layer_depth;
            let touching = neighbours(hm, seed)
                .filter(|&q| label[q] == si as u32)
                .map(|q| owner[q])
                .find(|&o| o != NONE)
                .map(|o| o & !FLANK);
            let in_seg = |q: usize, owner: &[u32]| label[q] == si as u32 && owner[q] == NONE;
            if let Some(obj) = touching {
                // A flank: claim it downhill for the object it hangs from.
                owner[seed] = obj | FLANK;
                objects[obj as usize].flank.push(seed as u32);
                stack.push(seed as u32);
                while let Some(c) = stack.pop() {
                    let c = c as usize;
                    for q in neighbours(hm, c) {
                        if in_seg(q, &owner) && h[q] <= h[c] + downhill_tol && h[q] >= cut {
                            owner[q] = obj | FLANK;
                            objects[obj as usize].flank.push(q as u32);
                            stack.push(q as u32);
                        }
                    }
                }
                continue;
            }
            let id = objects.len() as u32;
            let mut cells = vec![seed as u32];
            owner[seed] = id;
            stack.push(seed as u32);
            while let Some(c) = stack.pop() {
                let c = c as usize;
                for q in neighbours(hm, c) {
                    if in_seg(q, &owner) && h[q] >= cut && (h[q] - h[c]).abs() < p.max_step {
                        owner[q] = id;
                        cells.push(q as u32);
                        stack.push(q as u32);
                    }
                }
            }
            for part in split_at_necks(hm, h, label, cells, &mut owner, id, p.min_cells) {
                let top_h = top_height(h, &part);
                objects.push(Object {
                    segment: si,
                    cells: part,
                    peak_h: hs,
                    cut_h: cut,
                    top_h,
                    hidden_rim: 0.0,
                    flank: Vec::new(),
                    shouldered: false,
                });
            }
        }
    }
    // Drop specks, then index the surviving layers.
    objects.retain(|o| o.cells.len() >= p.min_cells);
    seg.objects = objects;
    for (oi, o) in seg.objects.iter_mut().enumerate() {
        for &c in &o.cells {
            seg.object_of_cell[c as usize] = oi as u32;
        }
    }
    mark_shoulders(hm, h, p, seg);
    // Rim cells next to something higher (another load on top, or the
    // neighbour that occludes part of this one) suggest the layer is not all seen.
    for oi in 0..seg.objects.len() {
        let (mut rim, mut covered) = (0usize, 0usize);
        for &c in &seg.objects[oi].cells {
            let c = c as usize;
            let mut on_rim = false;
            let mut under = false;
            for q in neighbours(hm, c) {
                if seg.object_of_cell[q] != oi as u32 {
                    on_rim = true;
                    if h[q] > h[c] + p.max_step {
                        under = true;
                    }
                }
            }
            if on_rim {
                rim += 1;
                if under {
                    covered += 1;
                }
            }
        }
        seg.objects[oi].hidden_rim = if rim == 0 {
            0.0
        } else {
            covered as f64 / rim as f64
        };
    }
}

/// Marks the top layers standing on a lower part of their load all round and
/// gives them that part's layers (and their flanks) as flank. A calibration
/// weight's knob is a top layer 20 mm above its body, and the step (with the
/// depth edge's dropped pixels between) segments the body apart as lower
/// layers; gripped alone, the knob held the fingers 20 mm above the body
/// (bench depth, seeds 11–16: 10 weights failed `width` and `depth`). A layer
/// qualifies when [`SHOULDER_SHARE`] of its rim cells see only steps down onto
/// foreground (cells without data do not count), at least
/// [`SHOULDER_CONTACT_SHARE`] of them touch such a step, and the load's centre
/// lies under it ([`SHOULDER_CENTRE_SHARE`]).
fn mark_shoulders(hm: &HeightMap, h: &[f32], p: &SegmentParams, seg: &mut Segmentation) {
    let flank_of = flank_owners(&seg.objects, hm.len(), |_| true);
    let mut shoulders: Vec<(usize, Vec<u32>)> = Vec::new();
    for (oi, o) in seg.objects.iter().enumerate() {
        let (mut rim, mut shouldered, mut contacts) = (0usize, 0usize, 0usize);
        let mut below: Vec<u32> = Vec::new();
        for &c in &o.cells {
            let mut on_rim = false;
            let mut all_lower = true;
            for q in neighbours(hm, c as usize) {
                let oq = seg.object_of_cell[q];
                if oq == oi as u32 {
                    continue;
                }
                on_rim = true;
                // No measurement beside a top layer (the depth edge's dropped
                // pixels, or the prediction's fill of them) shows neither the
                // floor nor a shoulder.
                if !hm.known(q) || hm.measured[q] == 0 {
                    continue;
                }
                // A step down onto foreground (not the floor) of any segment:
                // a load's lower part segments apart from its top across the step.
                let lower = h[q] > p.min_height && h[q] + p.max_step < h[c as usize];
                if !lower {
                    all_lower = false;
                    continue;
                }
                contacts += 1;
                if oq != NONE && !below.contains(&oq) {
                    below.push(oq);
                }
                if flank_of[q] != NONE && flank_of[q] != oi as u32 && !below.contains(&flank_of[q])
                {
                    below.push(flank_of[q]);
                }
            }
            if on_rim {
                rim += 1;
                shouldered += usize::from(all_lower);
            }
        }
        if !below.is_empty()
            && shouldered as f64 >= SHOULDER_SHARE * rim as f64
            && contacts as f64 >= SHOULDER_CONTACT_SHARE * rim as f64
        {
            shoulders.push((oi, below));
        }
    }
    for (oi, below) in shoulders {
        let cells: Vec<u32> = below
            .iter()
            .flat_map(|&b| {
                let b = &seg.objects[b as usize];
                b.cells.iter().chain(&b.flank).copied().collect::<Vec<_>>()
            })
            .collect();
        // A knob stands on the middle of its body; a lump or a smaller load
        // off the middle of a larger one's top is no part to open for.
        let top = &seg.objects[oi].cells;
        let (tc, wc) = (centroid(hm, top), centroid(hm, top.iter().chain(&cells)));
        let radius = (top.len() as f64 / std::f64::consts::PI).sqrt() * hm.cell;
        if (tc[0] - wc[0]).hypot(tc[1] - wc[1]) > SHOULDER_CENTRE_SHARE * radius {
            continue;
        }
        let o = &mut seg.objects[oi];
        o.flank.extend(cells);
        o.shouldered = true;
    }
}

/// Per cell, the object among those `keep` accepts whose flank holds it
/// ([`NONE`] elsewhere; a later object wins a cell two flanks share).
pub(crate) fn flank_owners(
    objs: &[Object],
    cells: usize,
    keep: impl Fn(&Object) -> bool,
) -> Vec<u32> {
    let mut owner = vec![NONE; cells];
    for (oi, o) in objs.iter().enumerate().filter(|(_, o)| keep(o)) {
        for &c in &o.flank {
            owner[c as usize] = oi as u32;
        }
    }
    owner
}

/// Farthest a knob's centre may lie from its load's (knob and shoulder
/// together), as a share of the knob's radius: the load's centre lies under
/// the knob. Bench weights (depth, seed 14) were 0.2–0.75 off; a lump on a
/// steel coil's top, 1.7 (hold rgbd, seed 11, attempt 34).
const SHOULDER_CENTRE_SHARE: f64 = 1.0;

/// Mean xy of cell centres.
fn centroid<'a>(hm: &HeightMap, cells: impl IntoIterator<Item = &'a u32>) -> [f64; 2] {
    let (mut x, mut y, mut n) = (0.0, 0.0, 0usize);
    for &c in cells {
        let (cx, cy) = hm.centre(c as usize);
        x += cx;
        y += cy;
        n += 1;
    }
    let n = n.max(1) as f64;
    [x / n, y / n]
}

/// Least share of a top layer's rim cells, counted in contacts with a lower
/// layer, for it to stand on a shoulder rather than in a ring of missing data.
const SHOULDER_CONTACT_SHARE: f64 = 0.25;

/// A part running on from a load's end may stand at most this share of the
/// load's height ...
const END_PART_HEIGHT_SHARE: f64 = 0.6;
/// ... and be at most this share of its width across ...
const END_PART_WIDTH_SHARE: f64 = 0.6;
/// ... and run along the load's axis at least this many times its own width
/// (noise blobs beside a load are about as long as wide).
const END_PART_ELONGATION: f64 = 1.5;
/// A load this many times longer than wide has ends a part can run on from.
const END_LOAD_ELONGATION: f64 = 1.5;

/// The extent along its segment's major axis of object `oi`'s load with the
/// thin, low parts running on from its ends: `(axis, lo, hi)`, the ends as
/// projections of world xy onto `axis`. None where no such part lies there.
///
/// A screwdriver's shaft (6–9 mm tall, 2–4σ of a bench sensor, a third of the
/// handle's width) segments apart from its handle across the step down, often
/// in pieces with gaps of a few cells where it sank under the noise, and the
/// load's centre taken from the handle alone lay 0.29 of its length off (bench
/// depth and rgbd, seed 11: every screwdriver's pose failed). The jaws stay on
/// the handle; only the estimate of the load's centre takes the parts. A part
/// is a unit segment within the load's width across its axis, at most
/// [`END_PART_HEIGHT_SHARE`] of its height and [`END_PART_WIDTH_SHARE`] of its
/// width, [`END_PART_ELONGATION`] times longer along the axis than across, its
/// centre beyond the load's end, and less than the load's width from the load
/// or a part already taken.
pub(crate) fn end_parts_extent(
    hm: &HeightMap,
    seg: &Segmentation,
    oi: usize,
) -> Option<([f64; 2], f64, f64)> {
    let so = seg.objects.get(oi)?.segment;
    let s = &seg.segments[so];
    if s.kind != SegmentKind::Unit || s.extent_major < END_LOAD_ELONGATION * s.extent_minor {
        return None;
    }
    let xy = |c: &u32| {
        let (x, y) = hm.centre(*c as usize);
        [x, y]
    };
    let pts: Vec<[f64; 2]> = s.cells.iter().map(xy).collect();
    let axes = super::fit::pca_xy(&pts)?;
    let (a, b) = (axes.major, axes.minor);
    let along = |p: [f64; 2]| p[0] * a[0] + p[1] * a[1];
    let across = |p: [f64; 2]| p[0] * b[0] + p[1] * b[1];
    let half = hm.cell / 2.0;
    // Span of cells (centres ± half a cell) along and across the axis.
    let span = |cells: &[u32]| {
        cells.iter().map(xy).fold(
            [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            |m, p| {
                let (s, t) = (along(p), across(p));
                [
                    m[0].min(s - half),
                    m[1].max(s + half),
                    m[2].min(t - half),
                    m[3].max(t + half),
                ]
            },
        )
    };
    let load = span(&s.cells);
    let (lo0, hi0) = (load[0], load[1]);
    let mid_across = pts.iter().map(|&p| across(p)).sum::<f64>() / pts.len() as f64;
    let half_width = s.extent_minor / 2.0;
    let mut parts: Vec<[f64; 2]> = seg
        .segments
        .iter()
        .enumerate()
        .filter(|&(i, part)| {
            i != so
                && part.kind == SegmentKind::Unit
                && part.top <= END_PART_HEIGHT_SHARE * s.top
                && part.extent_minor <= END_PART_WIDTH_SHARE * s.extent_minor
        })
        .filter_map(|(_, part)| {
            let m = span(&part.cells);
            let centre = 0.5 * (m[0] + m[1]);
            let inside =
                m[2] >= mid_across - half_width - half && m[3] <= mid_across + half_width + half;
            let elongated = m[1] - m[0] >= END_PART_ELONGATION * (m[3] - m[2]);
            (inside && elongated && (centre < lo0 || centre > hi0)).then_some([m[0], m[1]])
        })
        .collect();
    let (mut lo, mut hi) = (lo0, hi0);
    let gap = s.extent_minor;
    let before = parts.len();
    // Parts join in a chain from the load outwards.
    while let Some(k) = parts
        .iter()
        .position(|p| (p[1] > hi && p[0] - hi <= gap) || (p[0] < lo && lo - p[1] <= gap))
    {
        let p = parts.swap_remove(k);
        lo = lo.min(p[0]);
        hi = hi.max(p[1]);
    }
    (parts.len() < before).then_some((a, lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A 40 × 40 map of 1 cm cells over the floor z = 0 with noise σ, and the
    /// heights above the floor.
    fn noisy_floor(sigma: f32, seed: u64) -> (HeightMap, Vec<f32>) {
        let mut hm = HeightMap::new(0.0, 0.0, 0.01, 40, 40).expect("grid");
        let mut rng = Rng::new(seed);
        for k in 0..hm.len() {
            hm.insert(k, sigma * rng.normal() as f32, true);
        }
        let h = hm.top.clone();
        (hm, h)
    }

    /// Lumpy material filling a close view, at a tenth of hold scale (the
    /// helper's 1 cm cells): 0.4 m square under a 0.5 m grab, as a 4 m view
    /// under a 5 m grab. Its lumps' steps break it into many segments, yet the
    /// view is bulk as a whole. With a third of it bare floor it is not.
    #[test]
    fn a_close_view_full_of_lumpy_material_is_one_bulk_segment() {
        let sigma = 0.002;
        let params = SegmentParams {
            min_height: 3.0 * sigma,
            min_block_height: 1.5 * sigma,
            max_step: 0.01,
            min_cells: 4,
            layer_depth: 0.1,
            sigma,
            max_opening: 0.5,
            prediction_only: false,
            tool_digs: None,
        };
        let lumpy = |bare_share: f64| {
            let (mut hm, _) = noisy_floor(sigma, 3);
            let mut rng = Rng::new(9);
            // 4 × 4-cell lumps 5–25 cm tall: steps far above max_step.
            let lumps: Vec<f32> = (0..100).map(|_| rng.range(0.05, 0.25) as f32).collect();
            for k in 0..hm.len() {
                let (i, j) = (k % 40, k / 40);
                if (i as f64) >= 40.0 * (1.0 - bare_share) {
                    continue;
                }
                hm.top[k] += lumps[(j / 4) * 10 + i / 4];
            }
            let h = hm.top.clone();
            segment(&hm, &h, &params)
        };
        let full = lumpy(0.0);
        let kinds: Vec<SegmentKind> = full.segments.iter().map(|s| s.kind).collect();
        assert_eq!(kinds, vec![SegmentKind::Bulk], "{kinds:?}");
        assert!(full.objects.is_empty());
        let part = lumpy(0.35);
        assert!(part.foreground_share < 0.85, "{}", part.foreground_share);
        assert!(
            part.segments.iter().all(|s| s.kind == SegmentKind::Unit),
            "{:?}",
            part.segments.iter().map(|s| s.kind).collect::<Vec<_>>()
        );
    }

    /// A wide flat plateau over 60 % of the view is bulk on measured depth (half
    /// the view is material, and it is wider than two openings), but on a
    /// prediction alone it stays a unit load; material filling the view is bulk
    /// either way.
    #[test]
    fn on_a_prediction_alone_only_material_filling_the_view_is_bulk() {
        let sigma = 0.002;
        let kinds = |prediction_only: bool, covered: f64| {
            let params = SegmentParams {
                min_height: 3.0 * sigma,
                min_block_height: 1.5 * sigma,
                max_step: 0.01,
                min_cells: 4,
                layer_depth: 0.02,
                sigma,
                max_opening: 0.05,
                prediction_only,
                tool_digs: None,
            };
            let (mut hm, _) = noisy_floor(sigma, 5);
            for k in 0..hm.len() {
                if ((k % 40) as f64) < 40.0 * covered {
                    hm.top[k] += 0.1;
                }
            }
            let h = hm.top.clone();
            let seg = segment(&hm, &h, &params);
            seg.segments.iter().map(|s| s.kind).collect::<Vec<_>>()
        };
        assert_eq!(kinds(false, 0.6), vec![SegmentKind::Bulk]);
        assert_eq!(kinds(true, 0.6), vec![SegmentKind::Unit]);
        assert_eq!(kinds(true, 1.0), vec![SegmentKind::Bulk]);
    }

    #[test]
    fn a_small_load_a_few_sigma_tall_is_foreground_and_bare_floor_is_not() {
        let sigma = 0.002;
        let min_height = 3.0 * sigma;
        let params = SegmentParams {
            min_height,
            min_block_height: 0.5 * min_height,
            max_step: 4.0 * sigma,
            min_cells: 4,
            layer_depth: 0.03,
            sigma,
            max_opening: 0.085,
            prediction_only: false,
            tool_digs: None,
        };
        let (mut detected, mut speckle) = (0, 0);
        for seed in 0..20 {
            let (hm, mut h) = noisy_floor(sigma, seed);
            // A 3 x 3-cell load 2.5 sigma tall: below 3 sigma in most of its cells.
            for j in 18..21 {
                for i in 18..21 {
                    h[j * 40 + i] += 2.5 * sigma;
                }
            }
            let fg = foreground(&hm, &h, min_height, 0.5 * min_height);
            let load = (18..21)
                .flat_map(|j| (18..21).map(move |i| j * 40 + i))
                .filter(|&k| fg[k])
                .count();
            detected += (load >= 4) as usize;
            let (bare_map, bare) = noisy_floor(sigma, seed + 100);
            speckle += segment(&bare_map, &bare, &params).segments.len();
        }
        // Cell by cell at 3 sigma the load would show 4+ cells in about 1 of 20 maps.
        assert!(detected >= 15, "{detected} of 20");
        // Bare floor: stray cells (about 0.4 %) stay too scattered to form a segment.
        assert!(speckle <= 1, "{speckle} segments on 20 bare floors");
    }

    fn load_params(sigma: f32) -> SegmentParams {
        SegmentParams {
            min_height: 3.0 * sigma,
            min_block_height: 1.5 * sigma,
            max_step: 4.0 * sigma,
            min_cells: 4,
            layer_depth: 0.03,
            sigma,
            max_opening: 0.3,
            prediction_only: false,
            tool_digs: None,
        }
    }

    /// Raises the cells where `inside(i, j)` to `height` above the floor.
    fn raise(h: &mut [f32], height: f32, inside: impl Fn(i32, i32) -> bool) {
        for j in 0..40 {
            for i in 0..40 {
                if inside(i, j) {
                    h[(j * 40 + i) as usize] += height;
                }
            }
        }
    }

    /// Each object's centroid, in cells.
    fn centroids(seg: &Segmentation) -> Vec<[f64; 2]> {
        seg.objects
            .iter()
            .map(|o| {
                let n = o.cells.len() as f64;
                let (x, y) = o.cells.iter().fold((0.0, 0.0), |(x, y), &c| {
                    (x + (c % 40) as f64, y + (c / 40) as f64)
                });
                [x / n, y / n]
            })
            .collect()
    }

    /// A knob 20 mm above the middle of its round body segments apart from it
    /// across the step; it stands on the body all round and gets the body as
    /// its flank. The same knob off the middle, and a load on the bare
    /// floor, do not.
    #[test]
    fn a_knob_on_the_middle_of_its_body_stands_on_a_shoulder() {
        let sigma = 0.002;
        let disk = |ci: i32, cj: i32, r: i32| {
            move |i: i32, j: i32| (i - ci).pow(2) + (j - cj).pow(2) <= r * r
        };
        let knob_at = |ci: i32| {
            let (hm, mut h) = noisy_floor(sigma, 5);
            raise(&mut h, 0.05, disk(20, 20, 9));
            raise(&mut h, 0.02, disk(ci, 20, 3));
            let seg = segment(&hm, &h, &load_params(sigma));
            let top = seg
                .objects
                .iter()
                .max_by(|a, b| a.top_h.total_cmp(&b.top_h))
                .expect("objects")
                .clone();
            assert!(top.top_h > 0.065, "the knob is the highest layer");
            top
        };
        let centred = knob_at(20);
        assert!(centred.shouldered);
        assert!(
            centred.flank.len() > 150,
            "the body's cells are the knob's flank: {}",
            centred.flank.len()
        );
        assert!(!knob_at(25).shouldered, "a knob off the middle");
        let (hm, mut h) = noisy_floor(sigma, 5);
        raise(&mut h, 0.05, disk(20, 20, 5));
        let seg = segment(&hm, &h, &load_params(sigma));
        assert!(
            seg.objects.iter().all(|o| !o.shouldered),
            "a load on the floor"
        );
    }

    /// A long load (8 × 3 cells, 30 mm) with a thin part 11 mm tall running on
    /// from one end in two pieces, each two cells from the next (a
    /// screwdriver's handle and its shaft, sunk under the noise in places):
    /// the extent runs over both pieces. A like line beside the load, or a
    /// second load as tall beyond its end, is no part of it.
    #[test]
    fn a_thin_part_running_on_from_a_loads_end_extends_it() {
        let sigma = 0.002;
        let handle = |i: i32, j: i32| (6..14).contains(&i) && (18..21).contains(&j);
        let extent = |h: &[f32], hm: &HeightMap| {
            let seg = segment(hm, h, &load_params(sigma));
            let oi = seg
                .objects
                .iter()
                .position(|o| o.top_h > 0.025)
                .expect("the handle is an object");
            end_parts_extent(hm, &seg, oi).map(|(a, lo, hi)| {
                // Ends in x, whichever way the axis points.
                let (p, q) = (lo * a[0], hi * a[0]);
                (p.min(q), p.max(q))
            })
        };
        let (hm, mut h) = noisy_floor(sigma, 11);
        raise(&mut h, 0.03, handle);
        raise(&mut h, 0.011, |i, j| {
            j == 19 && ((16..22).contains(&i) || (24..30).contains(&i))
        });
        let (lo, hi) = extent(&h, &hm).expect("the shaft extends the handle");
        assert!(
            (lo - 0.06).abs() < 0.011 && (hi - 0.30).abs() < 0.011,
            "{lo:.3}..{hi:.3}"
        );

        let (hm, mut h) = noisy_floor(sigma, 11);
        raise(&mut h, 0.03, handle);
        raise(&mut h, 0.011, |i, j| j == 25 && (6..14).contains(&i));
        assert_eq!(extent(&h, &hm), None, "a line beside the load");

        let (hm, mut h) = noisy_floor(sigma, 11);
        raise(&mut h, 0.03, handle);
        raise(&mut h, 0.03, |i, j| (16..22).contains(&i) && j == 19);
        assert_eq!(extent(&h, &hm), None, "a load as tall beyond its end");
    }

    /// Two loads side by side across a two-cell gap that noise bridges at
    /// both ends are two objects, each centred on its own load.
    #[test]
    fn two_loads_bridged_across_a_narrow_gap_are_two_objects() {
        let sigma = 0.002;
        let (hm, mut h) = noisy_floor(sigma, 7);
        raise(&mut h, 0.05, |i, j| {
            (8..30).contains(&i) && ((8..16).contains(&j) || (18..26).contains(&j))
        });
        // The bridges: one cell each, at both ends of the gap.
        raise(&mut h, 0.05, |i, j| {
            (i == 8 || i == 29) && (16..18).contains(&j)
        });
        let seg = segment(&hm, &h, &load_params(sigma));
        assert_eq!(seg.segments.len(), 1, "the bridges join one segment");
        let mut c = centroids(&seg);
        assert_eq!(c.len(), 2, "objects at {c:?}");
        c.sort_by(|a, b| a[1].total_cmp(&b[1]));
        for (got, want) in c.iter().zip([[18.5, 11.5], [18.5, 21.5]]) {
            assert!(
                (got[0] - want[0]).abs() < 0.5 && (got[1] - want[1]).abs() < 0.5,
                "centroid {got:?}, load at {want:?}"
            );
        }
    }

    /// A ring (a coil's top, eye to sky) cut through by a gap on one diameter
    /// and bridged at both ends falls into two arcs whose centres lie in the
    /// bore: it stays one object, with the jaws to centre on the ring as a whole.
    #[test]
    fn a_ring_bridged_across_a_cut_stays_one_object() {
        let sigma = 0.002;
        let (hm, mut h) = noisy_floor(sigma, 8);
        let ring = |i: i32, j: i32| {
            let r2 = (i - 20).pow(2) + (j - 20).pow(2);
            (64..=225).contains(&r2)
        };
        raise(&mut h, 0.05, |i, j| ring(i, j) && !(19..21).contains(&i));
        raise(&mut h, 0.05, |i, j| {
            ring(i, j) && (19..21).contains(&i) && (j == 6 || j == 34)
        });
        let seg = segment(&hm, &h, &load_params(sigma));
        assert_eq!(seg.objects.len(), 1, "objects at {:?}", centroids(&seg));
    }

    /// One long load whose top thins to a single cell in the middle (a seam
    /// between a bundle's pipes) stays one object: its halves meet end to
    /// end, each long along the line joining them.
    #[test]
    fn a_long_load_thinned_to_one_cell_in_the_middle_stays_one_object() {
        let sigma = 0.002;
        let (hm, mut h) = noisy_floor(sigma, 10);
        raise(&mut h, 0.05, |i, j| {
            (4..36).contains(&i) && (17..21).contains(&j) && (!(19..21).contains(&i) || j == 18)
        });
        let seg = segment(&hm, &h, &load_params(sigma));
        let c = centroids(&seg);
        assert_eq!(c.len(), 1, "objects at {c:?}");
        assert!((c[0][0] - 20.0).abs() < 0.6, "centred at {:?}", c[0]);
    }

    /// One long load whose top narrows to half its width (a bundle seen at
    /// a slant, a slit of shadow part way across) stays one object: the two
    /// ends meet along too much of their width to be two loads.
    #[test]
    fn a_long_load_narrowed_to_half_its_width_stays_one_object() {
        let sigma = 0.002;
        let (hm, mut h) = noisy_floor(sigma, 9);
        raise(&mut h, 0.05, |i, j| {
            (4..36).contains(&i) && (17..21).contains(&j) && (i != 20 || j < 19)
        });
        let seg = segment(&hm, &h, &load_params(sigma));
        assert_eq!(seg.objects.len(), 1, "objects at {:?}", centroids(&seg));
    }
}
