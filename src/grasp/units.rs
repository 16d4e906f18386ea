//! The unit-load catalogue: loads the planner knows by their footprint.
//!
//! A stack of identical units (sacks, three tiers high) stands flush, and a
//! height map under a crane sensor's noise (σ of several centimetres) shows
//! no seam between tiers: the stack reads as one tall load. Jaws driven 60 %
//! of its height down reach past the top unit into the one below, which
//! stands a centimetre or two out of line, and collide with it. A request
//! may name the stowage plan's unit height (`unit_height_m`); where it does
//! not, a load whose top outlines a catalogued footprint is taken for a stack
//! of that unit, and the tier counts its height allows bound the grip
//! ([`UnitLoad::tiers`]).
//!
//! The catalogue is configuration (`[[unit_loads]]` in the serve TOML): a
//! terminal lists the bagged or baled units it handles. The default holds
//! one entry, the 50 kg sack.

use std::sync::{Arc, LazyLock};

use serde::{Deserialize, Serialize};

/// A unit load known by its footprint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnitLoad {
    /// What the terminal calls it (logged with the effective config).
    pub name: String,
    /// Range of the footprint's shorter side, m.
    pub short_side_m: [f64; 2],
    /// Range of the footprint's longer side, m.
    pub long_side_m: [f64; 2],
    /// Range of one unit's height, m.
    pub unit_height_m: [f64; 2],
}

/// Slack of a measured footprint against a catalogue entry's, per side, m.
/// Sacks 0.60–0.65 × 0.95–1.10 m measured 0.48–0.72 × 0.86–1.21 m under
/// hold sensor noise (seeds 11–12, 30 stacks); cotton bales, the nearest
/// other load, 1.30–1.35 m long.
pub const FOOTPRINT_TOL: f64 = 0.15;

/// Most tiers a catalogued stack is taken to have. Beyond three, a 0.25 m
/// sack's footprint is as likely a drum on end (0.88 m) or a fragment of a
/// coil, a big bag or a pipe bundle seen in part (hold seeds 11–12).
pub const MAX_TIERS: usize = 3;

/// Share of the catalogue's least unit height a tier may measure: a stack's
/// height from the top layer's plane runs 3–15 % under its true height,
/// while a single 0.25 m sack measured at most 0.26 m (read as two tiers of
/// 0.13 m, it would be gripped too shallow).
pub const TIER_LOW_SHARE: f64 = 0.9;

/// The unit heights a stack's measured height allows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tiers {
    /// The least unit height over the tier counts allowed, m.
    pub shortest: f64,
    /// The greatest, m.
    pub tallest: f64,
}

impl UnitLoad {
    /// Whether a load's top of `short` × `long` metres has this footprint.
    pub fn fits(&self, short: f64, long: f64) -> bool {
        let within = |v: f64, r: [f64; 2]| v >= r[0] - FOOTPRINT_TOL && v <= r[1] + FOOTPRINT_TOL;
        within(short, self.short_side_m) && within(long, self.long_side_m)
    }

    /// The unit heights of the tier counts (2 to [`MAX_TIERS`]) that a stack
    /// `height` metres tall allows, each clamped into the unit's range; None
    /// where only one unit fits (or none: a taller load is something else).
    pub fn tiers(&self, height: f64) -> Option<Tiers> {
        let [lo, hi] = self.unit_height_m;
        // Called per yaw of every catalogued load: folded, not collected.
        (2..=MAX_TIERS)
            .map(|n| height / n as f64)
            .filter(|h| *h >= TIER_LOW_SHARE * lo && *h <= hi)
            .map(|h| h.clamp(lo, hi))
            .fold(None, |t: Option<Tiers>, h| {
                Some(t.map_or(
                    Tiers {
                        shortest: h,
                        tallest: h,
                    },
                    |t| Tiers {
                        shortest: t.shortest.min(h),
                        tallest: t.tallest.max(h),
                    },
                ))
            })
    }

    /// Why this entry cannot be used, if it cannot.
    pub fn check(&self) -> Result<(), String> {
        for (field, r) in [
            ("short_side_m", self.short_side_m),
            ("long_side_m", self.long_side_m),
            ("unit_height_m", self.unit_height_m),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1]) {
                return Err(format!(
                    "unit_loads `{}`: {field} must be [min, max] with 0 < min <= max, got {r:?}",
                    self.name
                ));
            }
        }
        Ok(())
    }
}

/// The default catalogue: the 50 kg polypropylene sack, flat 600–650 ×
/// 950–1,100 mm (../shared/CARGO.md). CARGO.md gives no filled height; 0.15–0.25 m
/// is the simulator's range for it.
pub fn default_unit_loads() -> Arc<[UnitLoad]> {
    static DEFAULT: LazyLock<Arc<[UnitLoad]>> = LazyLock::new(|| {
        Arc::from(vec![UnitLoad {
            name: "sack_50kg".into(),
            short_side_m: [0.60, 0.65],
            long_side_m: [0.95, 1.10],
            unit_height_m: [0.15, 0.25],
        }])
    });
    DEFAULT.clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sack() -> UnitLoad {
        default_unit_loads()[0].clone()
    }

    #[test]
    fn a_sack_footprint_fits_and_a_bale_or_drum_does_not() {
        let s = sack();
        assert!(s.fits(0.62, 1.0));
        assert!(
            s.fits(0.48, 1.21),
            "noise widens or narrows a side by up to the slack"
        );
        assert!(!s.fits(0.53, 1.39), "a cotton bale is longer");
        assert!(!s.fits(0.60, 0.60), "a drum's top is round and short");
        assert!(!s.fits(1.0, 1.4), "a timber pack is wider");
    }

    #[test]
    fn tier_counts_bound_the_unit_height() {
        let s = sack();
        // One sack alone: no two-tier reading (0.26 / 2 = 0.13 < 0.9 × 0.15).
        assert_eq!(s.tiers(0.26), None);
        assert_eq!(s.tiers(0.20), None);
        // Two sacks of 0.19 m (measured 0.36): only two tiers fit.
        let t = s.tiers(0.36).unwrap();
        assert!((t.shortest - 0.18).abs() < 1e-9 && (t.tallest - 0.18).abs() < 1e-9);
        // 0.48 m: two of 0.24 or three of 0.16.
        let t = s.tiers(0.48).unwrap();
        assert!((t.shortest - 0.16).abs() < 1e-9);
        assert!((t.tallest - 0.24).abs() < 1e-9);
        // Two tiers a little under the least unit height are clamped into range.
        let t = s.tiers(0.28).unwrap();
        assert_eq!(t.shortest, 0.15);
        // A drum on end (0.80 m measured) is more than three sacks.
        assert_eq!(s.tiers(0.80), None);
    }

    #[test]
    fn a_malformed_entry_is_named() {
        let mut s = sack();
        s.unit_height_m = [0.3, 0.2];
        let e = s.check().unwrap_err();
        assert!(
            e.contains("sack_50kg") && e.contains("unit_height_m"),
            "{e}"
        );
        s.unit_height_m = [f64::NAN, 0.2];
        assert!(s.check().is_err());
        assert!(sack().check().is_ok());
    }
}
