//! Confidence calibration: the planner's raw score becomes an empirical
//! success probability.
//!
//! The map is isotonic regression (pool-adjacent-violators) of success on raw
//! score, fitted on a calibration split and applied, by linear interpolation
//! between the fitted blocks, to a separate test split. Isotonic keeps the
//! planner's ranking (a monotone map never swaps two grasps) and needs no
//! assumed shape; with few samples a block holds many grasps, so it does not
//! chase noise. Blocks are shrunk towards the overall rate by a Beta(1,1)-like
//! prior of [`PRIOR_WEIGHT`] samples, so a block of three successes does not
//! claim certainty.

use serde::{Deserialize, Serialize};

/// Pseudo-samples at the overall success rate added to every block.
pub const PRIOR_WEIGHT: f64 = 2.0;
/// Bins of the expected calibration error.
pub const ECE_BINS: usize = 10;

/// A monotone map from raw score to success probability.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Raw scores of the knots, ascending: each fitted block's lowest and highest score.
    pub raw: Vec<f64>,
    /// Success probability at each knot, non-decreasing.
    pub probability: Vec<f64>,
    /// Samples the map was fitted on.
    pub samples: usize,
}

impl Calibration {
    /// Isotonic fit of `outcomes` (success) on `scores`.
    pub fn fit(scores: &[f64], outcomes: &[bool]) -> Self {
        assert_eq!(scores.len(), outcomes.len());
        let n = scores.len();
        if n == 0 {
            return Self {
                raw: vec![0.0, 1.0],
                probability: vec![0.0, 1.0],
                samples: 0,
            };
        }
        let overall = outcomes.iter().filter(|&&o| o).count() as f64 / n as f64;
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
        // Blocks: lowest and highest score, sum of outcomes, count.
        let mut blocks: Vec<(f64, f64, f64, f64)> = Vec::new();
        for &i in &idx {
            blocks.push((scores[i], scores[i], outcomes[i] as u8 as f64, 1.0));
            while blocks.len() >= 2 {
                let (a, b) = (blocks[blocks.len() - 2], blocks[blocks.len() - 1]);
                if a.2 / a.3 >= b.2 / b.3 {
                    blocks.pop();
                    let last = blocks.last_mut().expect("two blocks");
                    *last = (a.0, b.1, a.2 + b.2, a.3 + b.3);
                } else {
                    break;
                }
            }
        }
        // Constant over each block's score range, linear across the gaps between blocks.
        let mut raw = Vec::with_capacity(2 * blocks.len());
        let mut probability = Vec::with_capacity(2 * blocks.len());
        for b in &blocks {
            let p = (b.2 + PRIOR_WEIGHT * overall) / (b.3 + PRIOR_WEIGHT);
            let p = probability.last().map_or(p, |&last: &f64| p.max(last));
            raw.extend([b.0, b.1]);
            probability.extend([p, p]);
        }
        Self {
            raw,
            probability,
            samples: n,
        }
    }

    /// The calibrated probability of a raw score.
    pub fn apply(&self, score: f64) -> f64 {
        let (r, p) = (&self.raw, &self.probability);
        if r.is_empty() {
            return score.clamp(0.0, 1.0);
        }
        if score <= r[0] {
            return p[0];
        }
        if score >= r[r.len() - 1] {
            return p[p.len() - 1];
        }
        let k = r.partition_point(|&x| x <= score);
        let (r0, r1, p0, p1) = (r[k - 1], r[k], p[k - 1], p[k]);
        if r1 - r0 < 1e-12 {
            return p1;
        }
        p0 + (p1 - p0) * (score - r0) / (r1 - r0)
    }
}

/// The service's calibrations, one per scenario and depth source, as
/// `scripts/eval_all.sh` writes them to `model/calibration.json` (each fitted on
/// its eval run's calibration split only).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSet {
    /// Keyed `hold/rgb`, `hold/rgbd`, `hold/depth`, `bench/rgb`, …: `hold` when the
    /// request carries a workspace, `bench` otherwise; the mode from the depth source.
    pub maps: std::collections::BTreeMap<String, Calibration>,
}

impl CalibrationSet {
    /// The key for a request: `with_workspace` picks the scenario, `source` the mode
    /// (`predicted` → rgb, `fused` → rgbd, `sensor` → depth).
    pub fn key(with_workspace: bool, source: &str) -> String {
        let scenario = if with_workspace { "hold" } else { "bench" };
        let mode = match source {
            "predicted" => "rgb",
            "fused" => "rgbd",
            _ => "depth",
        };
        format!("{scenario}/{mode}")
    }

    /// The calibrated confidence, or the raw score where no map fits the request.
    pub fn apply(&self, key: &str, raw: f64) -> f64 {
        self.maps.get(key).map_or(raw, |m| m.apply(raw))
    }
}

/// One reliability bin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    /// Lower edge of the bin's confidence range.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    pub count: usize,
    /// Mean confidence in the bin.
    pub confidence: f64,
    /// Success rate in the bin.
    pub accuracy: f64,
}

/// Reliability bins and the expected calibration error over [`ECE_BINS`]
/// equal-width bins: Σ (n_b / n) · |accuracy_b − confidence_b|.
pub fn reliability(confidences: &[f64], outcomes: &[bool]) -> (Vec<Bin>, f64) {
    let n = confidences.len();
    let mut bins: Vec<Bin> = (0..ECE_BINS)
        .map(|b| Bin {
            lo: b as f64 / ECE_BINS as f64,
            hi: (b + 1) as f64 / ECE_BINS as f64,
            count: 0,
            confidence: 0.0,
            accuracy: 0.0,
        })
        .collect();
    for (&c, &o) in confidences.iter().zip(outcomes) {
        let b = ((c.clamp(0.0, 1.0) * ECE_BINS as f64) as usize).min(ECE_BINS - 1);
        bins[b].count += 1;
        bins[b].confidence += c;
        bins[b].accuracy += o as u8 as f64;
    }
    let mut ece = 0.0;
    for b in &mut bins {
        if b.count > 0 {
            b.confidence /= b.count as f64;
            b.accuracy /= b.count as f64;
            ece += b.count as f64 / n.max(1) as f64 * (b.accuracy - b.confidence).abs();
        }
    }
    (bins, ece)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isotonic_fit_is_monotone_and_tracks_the_rate() {
        // Success probability rises with the score: 0.2 below 0.5, 0.9 above.
        let mut scores = Vec::new();
        let mut outcomes = Vec::new();
        for i in 0..200 {
            let s = i as f64 / 200.0;
            scores.push(s);
            outcomes.push(if s < 0.5 { i % 5 == 0 } else { i % 10 != 0 });
        }
        let c = Calibration::fit(&scores, &outcomes);
        assert!(c.probability.windows(2).all(|w| w[0] <= w[1]));
        assert!((c.apply(0.2) - 0.2).abs() < 0.1, "{}", c.apply(0.2));
        assert!((c.apply(0.8) - 0.9).abs() < 0.1, "{}", c.apply(0.8));
        let calibrated: Vec<f64> = scores.iter().map(|&s| c.apply(s)).collect();
        let (_, ece) = reliability(&calibrated, &outcomes);
        let (_, raw_ece) = reliability(&scores, &outcomes);
        assert!(ece < 0.05 && ece < raw_ece, "ece {ece} raw {raw_ece}");
    }

    #[test]
    fn ece_of_a_perfectly_calibrated_bin_is_zero_and_of_overconfidence_is_the_gap() {
        let outcomes: Vec<bool> = (0..10).map(|i| i < 7).collect();
        let (_, ece) = reliability(&[0.7; 10], &outcomes);
        assert!(ece.abs() < 1e-12);
        let (bins, ece) = reliability(&[0.95; 10], &outcomes);
        assert!((ece - 0.25).abs() < 1e-12);
        assert_eq!(bins[9].count, 10);
    }
}
