//! The hold protocol's digs over many seeds, from sensor depth, without the
//! rest of the eval: every bulk attempt (the protocol's bulk cell) of each test
//! split, planned through the service's pipeline and judged by the eval's
//! judge. Prints the digs that pass per seed and in all, and how the top
//! bite's estimate compares with the judge's bite where both jaws are in view.
//!
//! cargo run --release --example dig_sweep -- 11 80

use quaygrasp::eval::{attempt, judge, protocol, request, Mode};
use quaygrasp::grasp::GraspKind;
use quaygrasp::service::{reconstruct_and_plan, request::validate};
use quaygrasp::sim::Scenario;
use rayon::prelude::*;

/// Attempts of a hold test split (`quaygrasp eval --scenes 375`).
const SCENES: usize = 375;

/// One dig attempt: whether it passed, and judged / estimated bite where the
/// top bite's jaws are both in view.
fn dig(seed: u64, k: usize) -> (bool, Option<f64>) {
    let frame = attempt(Scenario::Hold, seed, k, true);
    let fail = |e: &dyn std::fmt::Display| -> ! { panic!("seed {seed}, attempt {k}: {e}") };
    let decoded =
        validate(request(&frame, Mode::Depth), &Default::default(), 5).unwrap_or_else(|e| fail(&e));
    let planned = reconstruct_and_plan(decoded, None).unwrap_or_else(|e| fail(&e));
    let Some(top) = planned.grasps.first() else {
        return (false, None);
    };
    let verdict = judge::judge(&frame.scene, top);
    let ratio = (top.kind == GraspKind::Dig && top.features.edge_rim == 0.0)
        .then(|| top.bite_volume_m3.zip(verdict.bite_m3))
        .flatten()
        .filter(|&(estimate, _)| estimate > 0.0)
        .map(|(estimate, judged)| judged / estimate);
    (verdict.success(), ratio)
}

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("seeds are integers"))
        .collect();
    let (first, last) = match args[..] {
        [a, b] if a <= b => (a, b),
        [a] => (a, a),
        _ => {
            eprintln!("usage: dig_sweep FIRST_SEED [LAST_SEED]");
            std::process::exit(2);
        }
    };
    let cells = protocol(Scenario::Hold, true);
    let bulk: Vec<usize> = (0..SCENES)
        .filter(|k| cells[k % cells.len()].class == "bulk")
        .collect();
    let jobs: Vec<(u64, usize)> = (first..=last)
        .flat_map(|s| bulk.iter().map(move |&k| (s, k)))
        .collect();
    let results: Vec<(u64, bool, Option<f64>)> = jobs
        .par_iter()
        .map(|&(s, k)| {
            let (ok, ratio) = dig(s, k);
            (s, ok, ratio)
        })
        .collect();
    for s in first..=last {
        let of_seed: Vec<_> = results.iter().filter(|r| r.0 == s).collect();
        let passed = of_seed.iter().filter(|r| r.1).count();
        println!("seed {s}: {passed} of {} digs", of_seed.len());
    }
    let passed = results.iter().filter(|r| r.1).count();
    println!(
        "seeds {first}-{last}: {passed} of {} digs ({:.1} %)",
        results.len(),
        100.0 * passed as f64 / results.len().max(1) as f64
    );
    let mut ratios: Vec<f64> = results.iter().filter_map(|r| r.2).collect();
    if !ratios.is_empty() {
        ratios.sort_by(f64::total_cmp);
        let at = |q: f64| ratios[((ratios.len() - 1) as f64 * q).round() as usize];
        println!(
            "top bites with both jaws in view: {}; judged / estimated bite: median {:.3}, 10th-90th percentile {:.2}-{:.2}",
            ratios.len(),
            at(0.5),
            at(0.1),
            at(0.9)
        );
    }
}
