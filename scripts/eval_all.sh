#!/usr/bin/env bash
# The whole grasp-quality evaluation (issue 5): both protocols in all three modes,
# through the service's pipeline with the committed model, then the service's
# confidence calibration (model/calibration.json) from each run's calibration split.
#
#   scripts/eval_all.sh [OUT]     (default OUT = eval/)
#
# Seeds: test 11, calibration 11 + 1000003; both disjoint from the depth model's.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-eval}"
ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh | tail -n 1)"
export ORT_DYLIB_PATH
cargo build --release --locked --bin quaygrasp >&2
start=$(date +%s)
for scenario in bench hold; do
    scenes=135; [[ $scenario == hold ]] && scenes=375
    for mode in rgb rgbd depth; do
        # 1875 calibration scenes for every run, five times the hold's test split: the
        # isotonic fit's own noise was most of the ECE (hold depth 0.064 with 1x, 0.043
        # with 3x). It is the calibration split's size that sets that noise, not its
        # ratio to the test split, so the bench gets as many as the hold: with five times
        # its 135 (675), bench ECE over seeds 11-14 was 0.023-0.051, with 1875 0.009-0.048.
        target/release/quaygrasp eval --scenario "$scenario" --scenes "$scenes" --seed 11 \
            --calibration-scenes 1875 \
            --mode "$mode" --out "$OUT/${scenario}_${mode}"
    done
done
protocol_s=$(( $(date +%s) - start ))
echo "protocol set (2 protocols x 3 modes): ${protocol_s} s" >&2
# The hold with sensor depth again, each request carrying the stowage plan's unit
# height (unit_height_m), as a crane system that knows its cargo sends it. These runs
# report only; the service's calibration maps come from the runs above.
for mode in rgbd depth; do
    target/release/quaygrasp eval --scenario hold --scenes 375 --seed 11 \
        --calibration-scenes 1875 --unit-height-hint \
        --mode "$mode" --out "$OUT/hold_${mode}_unit_height"
done
python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
maps, rows = {}, []

def row(scenario, mode, d):
    r = json.load(open(os.path.join(d, "results.json")))
    o = r["overall"]
    worst = min(r["classes"].items(), key=lambda kv: kv[1]["success_rate"])
    return {"scenario": scenario, "mode": mode, "attempts": o["attempts"],
            "success_rate": o["success_rate"], "pose_accuracy": o["pose_accuracy"],
            "ece": o["ece"], "ece_raw": o["ece_raw"], "worst_class": worst[0],
            "worst_class_success": worst[1]["success_rate"],
            "dig_success": r["classes"].get("bulk", {}).get("success_rate"),
            "no_passing_pick": o["no_passing_pick"],
            "depth_abs_rel": r["depth"]["abs_rel"], "wall_s": r["wall_s"]}

for scenario in ("bench", "hold"):
    for mode in ("rgb", "rgbd", "depth"):
        d = os.path.join(out, f"{scenario}_{mode}")
        maps[f"{scenario}/{mode}"] = json.load(open(os.path.join(d, "calibration.json")))
        rows.append(row(scenario, mode, d))
for mode in ("rgbd", "depth"):
    rows.append(row("hold", mode + "+unit_height", os.path.join(out, f"hold_{mode}_unit_height")))
json.dump({"maps": maps}, open("model/calibration.json", "w"), indent=1)
json.dump(rows, open(os.path.join(out, "summary.json"), "w"), indent=1)
for x in rows:
    pose = "n/a" if x["pose_accuracy"] is None else "%.1f %%" % (100 * x["pose_accuracy"])
    dig = "" if x["dig_success"] is None else "  dig %.1f %%" % (100 * x["dig_success"])
    print("%-5s %-17s success %5.1f %%  pose %s  ECE %.3f (raw %.3f)  worst %s %.0f %%%s  no passing pick %d" % (
        x["scenario"], x["mode"], 100 * x["success_rate"], pose, x["ece"], x["ece_raw"],
        x["worst_class"], 100 * x["worst_class_success"], dig, x["no_passing_pick"]))
PY
echo "eval set: $(( $(date +%s) - start )) s (the 6 protocol runs ${protocol_s} s of it); calibration -> model/calibration.json" >&2
