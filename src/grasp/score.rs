//! Confidence from evidence. Each feature maps to a factor in (0, 1] and the
//! confidence is their product: one bad piece of evidence (no depth under the
//! jaws, a neighbour touching them) is enough to distrust a grasp however good
//! the rest looks. The factors are hand-set; the raw features stay on every
//! grasp ([`GraspFeatures`]) so that a calibration can be fitted to outcomes.

/// The raw evidence behind a grasp's confidence.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct GraspFeatures {
    /// RMS residual of a plane through the top-layer points, m: how clean the surface is.
    pub fit_rms: f64,
    /// Height noise σ of the frame, m: the scale residuals and clearances are judged by.
    pub noise_sigma: f64,
    /// Share of the contact (or bite) footprint holding sensor-measured depth.
    pub valid_share: f64,
    /// Share of the jaws' swept cells with no depth at all (occluded or holes).
    pub unknown_share: f64,
    /// Free lateral margin beyond the jaws' outer faces, m (capped at the tested maximum).
    pub clearance: f64,
    /// The largest margin tested, m: `clearance` relative to this is the clearance score.
    pub clearance_tested: f64,
    /// Lateral room per side between object and open jaw, m.
    pub opening_margin: f64,
    /// How far the jaws reach down past the top, m.
    pub grip_depth: f64,
    /// `grip_depth` over the gripper's finger depth.
    pub depth_ratio: f64,
    /// Width over the gripper's maximum opening.
    pub width_ratio: f64,
    /// Distance of the tool's footprint from the hatch edges, m (large without a workspace).
    pub reach_margin: f64,
    /// Top-layer points behind the fit.
    pub points: u32,
    /// Top of the object (or bite surface) above the floor plane, m.
    pub height: f64,
    /// Tilt of the fitted top surface, radians.
    pub tilt: f64,
    /// Share of the object's rim bordering unseen cells or the view's edge.
    pub hidden_rim: f64,
    /// Pick: approximate share of the object's rim on the image border: it
    /// runs out of view, so its extent (and width) may be larger than
    /// measured. Dig: share of the jaws' footprints out of view, where the
    /// grab lands on material nobody measured.
    pub edge_rim: f64,
    /// Width in cells of the height map: below ~2 the width is mostly quantisation.
    pub width_cells: f64,
    /// Width excess over the narrower neighbouring yaw sample (relative):
    /// 0 when the jaws meet faces square-on, larger when they close on corners.
    pub face_skew: f64,
    /// Width excess over the object's narrowest direction (relative): closing
    /// across the minor axis balances the load and leaves most room.
    pub width_excess: f64,
    /// Dig: bite volume over the volume of a full bite (footprint × finger depth).
    pub fill_ratio: f64,
    /// Dig: height of the bite surface within the reachable material, 0 = lowest, 1 = highest.
    pub height_rank: f64,
    /// Dig: the estimated bite over half the grab's rated capacity, when the
    /// request gives one (0 without): below 1 the bite is expected to take
    /// less than half a grab.
    #[serde(default)]
    pub capacity_fill: f64,
    /// Pick: the object's footprint over the median footprint of its peers
    /// (other fully seen top layers of about its height; 0 without peers).
    /// A hold is loaded with one lot, so a top layer twice its peers' size
    /// is most likely two loads touching, merged (see `candidates`).
    #[serde(default)]
    pub peer_area_ratio: f64,
}

/// Footprint ratios to the peers' (see [`GraspFeatures::peer_area_ratio`])
/// over which the pick loses up to [`MERGED_PENALTY`] of its confidence.
const MERGED_RATIO: (f64, f64) = (1.4, 2.0);
/// Largest share of a pick's confidence lost to looking like two loads.
const MERGED_PENALTY: f64 = 0.45;

/// Confidence of a top-down pick, in [0, 1].
pub fn pick_confidence(f: &GraspFeatures) -> f64 {
    // Residual relative to noise plus a curvature allowance (coil tops are curved).
    let fit_scale = 3.0 * f.noise_sigma + 0.1 * f.grip_depth + 1e-4;
    let fit = 1.0 / (1.0 + (f.fit_rms / fit_scale).powi(2));
    let valid = 0.35 + 0.65 * f.valid_share.clamp(0.0, 1.0);
    let unknown = 1.0 - 0.6 * f.unknown_share.clamp(0.0, 1.0);
    let clear = if f.clearance_tested > 0.0 {
        0.55 + 0.45 * (f.clearance / f.clearance_tested).clamp(0.0, 1.0)
    } else {
        1.0
    };
    // Fingers short of their depth (or of 60 % of a shorter load's height)
    // hold the load by its top edge only: it tips out as the jaws close.
    let needed = (f.grip_depth / f.depth_ratio.max(1e-6)).min(0.6 * f.height);
    let depth = (f.grip_depth / needed.max(1e-6))
        .clamp(0.0, 1.0)
        .powi(3)
        .max(0.05);
    let width = if f.width_ratio > 0.95 { 0.75 } else { 1.0 };
    let face = (1.0 - f.face_skew).clamp(0.3, 1.0);
    let minor = 1.0 - 0.15 * f.width_excess.clamp(0.0, 1.0);
    let quantised = (f.width_cells / 3.0).clamp(0.3, 1.0);
    let margin = 0.7 + 0.3 * (f.opening_margin / (3.0 * f.noise_sigma + 1e-3)).clamp(0.0, 1.0);
    let hidden = 1.0 - 0.5 * f.hidden_rim.clamp(0.0, 1.0);
    let edge = (1.0 - 2.0 * f.edge_rim).clamp(0.3, 1.0);
    let tilt = (1.0 - f.tilt / 0.6).clamp(0.3, 1.0);
    let points = 1.0 - (-(f.points as f64) / 25.0).exp();
    let merged = 1.0
        - MERGED_PENALTY
            * ((f.peer_area_ratio - MERGED_RATIO.0) / (MERGED_RATIO.1 - MERGED_RATIO.0))
                .clamp(0.0, 1.0);
    let c = 0.97
        * fit
        * valid
        * unknown
        * clear
        * depth
        * width
        * face
        * minor
        * quantised
        * margin
        * hidden
        * edge
        * tilt
        * points
        * merged;
    c.clamp(0.0, 1.0)
}

/// Confidence of a grab bite into bulk material, in [0, 1]. What counts
/// first is that the bite fills the grab: a full bite on a lower level beats
/// a thin crest (the fill counts linearly: its square root chose crests that
/// took under half the capacity, hold depth seeds 11–26, 3 attempts of 240),
/// and a bite sure to fill half the grab's capacity beats one that barely
/// might ([`SURE_BITE_MARGIN`]). Among those, the highest material is dug
/// first (practice on grab unloaders).
pub fn dig_confidence(f: &GraspFeatures) -> f64 {
    let rank = 1.0 - HEIGHT_RANK_WEIGHT + HEIGHT_RANK_WEIGHT * f.height_rank.clamp(0.0, 1.0);
    // Material depth over the tank top, relative to a full bite.
    let depth = (f.height / f.grip_depth.max(1e-6)).clamp(0.3, 1.0);
    let fill = f.fill_ratio.clamp(0.05, 1.0);
    // A jaw out of view lands where nothing was measured.
    let seen = (1.0 - f.edge_rim).clamp(0.0, 1.0);
    let valid = 0.35 + 0.65 * f.valid_share.clamp(0.0, 1.0);
    let unknown = 1.0 - 0.6 * f.unknown_share.clamp(0.0, 1.0);
    let clear = if f.clearance_tested > 0.0 {
        0.7 + 0.3 * (f.reach_margin / f.clearance_tested).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let short = if f.capacity_fill > 0.0 {
        bite_margin_factor(f.capacity_fill)
    } else {
        1.0
    };
    (0.95 * rank * depth * fill * valid * unknown * clear * seen * short).clamp(0.0, 1.0)
}

/// Share of its confidence kept by a bite expected to take less than half
/// the grab's rated capacity: it ranks below every bite expected to fill
/// half a grab, unless those are far less certain. A bite under half a
/// grab's capacity wastes a cycle of the crane (the eval's `bite` rule).
const SHORT_BITE_FACTOR: f64 = 0.3;

/// The estimate over half the capacity at which a bite is taken to fill
/// half a grab for certain; between 1 and this margin the confidence rises
/// from [`SHORT_BITE_FACTOR`] to whole. An estimate is only as good as what
/// was seen: on hold depth (seeds 11–40, the top bite of each dig) the
/// judge's bite was 0.93 of the estimate at the 10th percentile with both
/// jaws in view, 0.81 over all, and a jaw out of view was the most of the
/// misses (see `dig::TOP_NOISE_SIGMAS`).
const SURE_BITE_MARGIN: f64 = 1.5;

/// How much the bite surface's height within the reachable material counts:
/// the highest material first, among bites equally sure to fill half a grab.
/// At 0.7, with a bite's margin counting only below 1, the crest's bite
/// barely over half the capacity outranked surer ones lower down: hold depth
/// digs 407 of 450 (seeds 11-40) and 527 of 600 (41-80, held out), against
/// 416 and 542 with this weight and a margin of 1.6 on estimates from the
/// cells' raw tops, and 415 and 542 with [`SURE_BITE_MARGIN`] on estimates
/// below the tops' noise.
const HEIGHT_RANK_WEIGHT: f64 = 0.15;

/// Share of its confidence a bite keeps for its estimate's margin over half
/// the grab's capacity (`capacity_fill`): [`SHORT_BITE_FACTOR`] below 1,
/// rising linearly to 1 at [`SURE_BITE_MARGIN`].
fn bite_margin_factor(capacity_fill: f64) -> f64 {
    if capacity_fill < 1.0 {
        SHORT_BITE_FACTOR
    } else {
        let t = ((capacity_fill - 1.0) / (SURE_BITE_MARGIN - 1.0)).min(1.0);
        SHORT_BITE_FACTOR + (1.0 - SHORT_BITE_FACTOR) * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clean pick on a 1 m load with 0.5 m fingers, gripping `grip` deep.
    fn pick(grip: f64, height: f64) -> GraspFeatures {
        GraspFeatures {
            noise_sigma: 0.02,
            valid_share: 1.0,
            opening_margin: 0.1,
            grip_depth: grip,
            depth_ratio: grip / 0.5,
            width_ratio: 0.5,
            points: 500,
            height,
            width_cells: 20.0,
            ..Default::default()
        }
    }

    #[test]
    fn fingers_short_of_their_depth_lose_most_of_the_confidence() {
        let full = pick_confidence(&pick(0.5, 1.0));
        assert!(full > 0.8, "{full}");
        // Half the finger depth on a load taller than it: the load hangs by its
        // top edge.
        assert!(pick_confidence(&pick(0.25, 1.0)) < 0.15 * full);
        // On a load 0.4 m tall, 0.24 m (60 % of it) is a full grip.
        let low = pick_confidence(&pick(0.24, 0.4));
        assert!((low - full).abs() < 1e-9, "{low} vs {full}");
    }

    #[test]
    fn a_layer_twice_its_peers_size_loses_confidence_and_peers_alike_do_not() {
        let base = pick_confidence(&pick(0.5, 1.0));
        let with_ratio = |r: f64| {
            pick_confidence(&GraspFeatures {
                peer_area_ratio: r,
                ..pick(0.5, 1.0)
            })
        };
        // No peers (0), a peer's size, and a larger one within the lot's spread.
        for r in [0.0, 0.5, 1.0, 1.4] {
            assert!((with_ratio(r) - base).abs() < 1e-12, "ratio {r}");
        }
        assert!(with_ratio(1.7) < base && with_ratio(1.7) > with_ratio(2.0));
        let merged = with_ratio(2.0);
        assert!((merged - (1.0 - MERGED_PENALTY) * base).abs() < 1e-12);
        assert_eq!(with_ratio(3.0), merged);
    }

    /// A bite with 1 m fingers into material 2 m deep, measured throughout.
    fn bite(height_rank: f64, fill_ratio: f64, out_of_view: f64) -> GraspFeatures {
        GraspFeatures {
            valid_share: 1.0,
            grip_depth: 1.0,
            height: 2.0,
            height_rank,
            fill_ratio,
            edge_rim: out_of_view,
            ..Default::default()
        }
    }

    #[test]
    fn a_full_bite_below_the_crest_beats_a_half_empty_one_on_it() {
        let crest = dig_confidence(&bite(1.0, 0.5, 0.0));
        let full_lower = dig_confidence(&bite(0.5, 1.0, 0.0));
        assert!(full_lower > crest, "{full_lower} vs {crest}");
        // Between equal bites the higher still wins.
        assert!(dig_confidence(&bite(1.0, 1.0, 0.0)) > full_lower);
    }

    #[test]
    fn a_jaw_out_of_view_costs_its_share_of_the_confidence() {
        let seen = dig_confidence(&bite(1.0, 1.0, 0.0));
        let half = dig_confidence(&bite(1.0, 1.0, 0.5));
        assert!((half - 0.5 * seen).abs() < 1e-9, "{half} vs {seen}");
        assert_eq!(dig_confidence(&bite(1.0, 1.0, 1.0)), 0.0);
    }

    #[test]
    fn a_bite_short_of_half_the_rated_capacity_ranks_below_one_that_fills_it() {
        // A crest bite fills 0.95 of the footprint, one at the foot 1.0; the
        // grab rates 3.8 m³ of a 2 m³ footprint, so the crest takes 1.9 m³, half.
        let mut crest = bite(1.0, 0.95, 0.0);
        let mut lower = bite(0.0, 1.0, 0.0);
        assert!(dig_confidence(&crest) > dig_confidence(&lower));
        crest.capacity_fill = 0.99;
        lower.capacity_fill = 1.66;
        assert!(dig_confidence(&crest) < dig_confidence(&lower));
        // Without a capacity (0) nothing changes, and a sure one loses nothing.
        crest.capacity_fill = SURE_BITE_MARGIN;
        assert_eq!(
            dig_confidence(&crest),
            dig_confidence(&bite(1.0, 0.95, 0.0))
        );
    }

    #[test]
    fn a_bite_barely_over_half_the_capacity_ranks_below_a_sure_one_lower_down() {
        // An estimate is uncertain, so 1.05 times half the capacity on the
        // crest is less sure than 1.5 times it lower down.
        let mut crest = bite(1.0, 0.8, 0.0);
        let mut lower = bite(0.3, 1.0, 0.0);
        crest.capacity_fill = 1.05;
        lower.capacity_fill = 1.5;
        assert!(dig_confidence(&lower) > dig_confidence(&crest));
        // The margin rises steadily up to a sure bite, and no further.
        let at = bite_margin_factor;
        assert_eq!(at(0.5), SHORT_BITE_FACTOR);
        assert_eq!(at(1.0), SHORT_BITE_FACTOR);
        assert!(at(1.0) < at(1.3) && at(1.3) < at(SURE_BITE_MARGIN));
        assert_eq!(at(SURE_BITE_MARGIN), 1.0);
        assert_eq!(at(3.0), 1.0);
        // Between equally sure bites the higher still wins.
        lower.capacity_fill = 2.0;
        let mut high = lower;
        high.height_rank = 1.0;
        assert!(dig_confidence(&high) > dig_confidence(&lower));
    }
}
