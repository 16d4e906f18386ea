"""Evaluation of every arm, export of the winner, latency, figure, fixture, metrics.json, MODEL_CARD.md."""
from __future__ import annotations

import copy
import datetime
import json
import os
import time

import numpy as np
import onnx
import torch

from . import export as ex
from .data import Split
from .evaluate import evaluate, evaluate_sensor, ort_predictor, plane_predictor, ratio_breakdown, torch_predictor
from .figure import render
from .fixture import write_fixture
from .net import count_macs, count_params, set_export_mode
from .train import load_model

SCEN = ("hold", "bench")
TARGET = {"hold_abs_rel_max": 0.06, "hold_delta1_min": 0.96}


def _r(x, n=4):
    return None if x is None else float(f"{x:.{n}g}")


def finish(a, th, plan, timings, s1_path, arm_paths, log, t_start):
    t0 = time.time()
    torch.set_num_threads(2)
    cache = os.path.join(a.data, "cache")
    val = {s: Split(os.path.join(cache, f"val_{s}")) for s in SCEN}
    test = {s: Split(os.path.join(cache, f"test_{s}")) for s in SCEN}
    models = {"stage1": load_model(s1_path)}
    for arm, p in arm_paths.items():
        models[arm] = load_model(p)

    # ---- validation: chooses the exported arm (mean AbsRel over both scenarios)
    val_res = {}
    for name in ("l1", "cgan"):
        m = models[name][0]
        val_res[name] = {s: evaluate(torch_predictor(m), val[s])["all"] for s in SCEN}
        log(f"val {name}: " + ", ".join(f"{s} AbsRel {val_res[name][s]['abs_rel']:.4f}" for s in SCEN))
    score = {n: float(np.mean([val_res[n][s]["abs_rel"] for s in SCEN])) for n in val_res}
    winner = min(score, key=lambda n: (score[n], n != "l1"))  # tie -> the simpler CNN-only arm
    log(f"winner on validation: {winner} ({score})")

    # ---- test: every arm (PyTorch eager), the plane baseline and the simulated sensor
    test_res = {}
    for name in ("stage1", "l1", "cgan"):
        test_res[name] = {s: evaluate(torch_predictor(models[name][0]), test[s]) for s in SCEN}
        log(f"test {name}: " + ", ".join(
            f"{s} AbsRel {test_res[name][s]['all']['abs_rel']:.4f} d1 {test_res[name][s]['all']['delta1']:.4f}"
            for s in SCEN))
    # the hold without a workspace: the service then feeds the plane prior
    hold_plane = copy.copy(test["hold"])
    hold_plane.prior = hold_plane.plane_prior
    baseline = {s: evaluate(plane_predictor(), test[s]) for s in SCEN}
    baseline_plane = {"hold": evaluate(plane_predictor(), hold_plane), "bench": baseline["bench"]}
    sensor = {s: evaluate_sensor(test[s]) for s in SCEN}
    timings["eval_torch_s"] = time.time() - t0

    # ---- export the winner
    t1 = time.time()
    net, ck = models[winner]
    net = net.eval()
    onnx_path = os.path.join(a.out, "quaydepth.onnx")
    set_export_mode(net, True)
    info = ex.export_onnx(net, onnx_path, extra_meta={
        "quaygrasp.arm": winner, "quaygrasp.training_seed": a.seed,
        "quaygrasp.trained": datetime.date.today().isoformat()}, log=log)
    set_export_mode(net, False)
    log(f"exported {info}")
    sess = ex.ort_session(onnx_path, threads=1)
    # parity on full frames: PyTorch eager (pixel_shuffle form) vs onnxruntime (1 thread)
    parity = 0.0
    for s in SCEN:
        idx = slice(0, 16)
        tp = torch_predictor(net)(test[s].rgb[idx], test[s].prior[idx])
        op = ort_predictor(sess)(test[s].rgb[idx], test[s].prior[idx])
        parity = max(parity, float(np.abs(tp - op).max()))
    log(f"max |torch - ort| over 32 test frames: {parity:.3g}")
    onnx_test = {s: evaluate(ort_predictor(sess), test[s]) for s in SCEN}
    onnx_no_workspace = {"hold": evaluate(ort_predictor(sess), hold_plane)}
    breakdown = {s: ratio_breakdown(ort_predictor(sess), test[s]) for s in SCEN}
    lat = {"ort_1_thread": ex.ort_latency(onnx_path, 1, runs=100),
           "ort_2_threads": ex.ort_latency(onnx_path, 2, runs=50),
           "ort_1_thread_batch4": ex.ort_latency(onnx_path, 1, runs=20, batch=4)}
    lat["ort_1_thread_batch4"]["per_frame_ms"] = lat["ort_1_thread_batch4"]["median_ms"] / 4
    torch.set_num_threads(1)
    with torch.no_grad():
        x, p = torch.rand(1, 3, 240, 320), torch.ones(1, 1, 240, 320)
        for _ in range(3):
            net(x, p)
        ts = []
        for _ in range(20):
            t = time.perf_counter()
            net(x, p)
            ts.append((time.perf_counter() - t) * 1000)
    lat["torch_eager_1_thread"] = {"median_ms": float(np.median(ts))}
    torch.set_num_threads(2)
    log(f"latency: {json.dumps(lat)}")
    timings["export_and_latency_s"] = time.time() - t1

    # ---- figure and fixture
    rows = []
    for s, picks in (("hold", (3, 17, 42)), ("bench", (3, 17, 42))):
        sp = test[s]
        picks = [i for i in picks if i < len(sp)] or [0]
        dn = ort_predictor(sess)(sp.rgb[picks], sp.prior[picks])
        for j, i in enumerate(picks):
            rows.append((f"{s} test #{i}", np.asarray(sp.rgb[i]), sp.depth[i] * 0.001, dn[j] * sp.h[i]))
    fig = render(rows, os.path.join(a.out, "samples.png"))
    fx = write_fixture(net, sess, test, a.fixture, onnx_path, log=log)

    # ---- metrics.json
    gmac = count_macs(net) / 1e9
    params = count_params(net)
    timings["report_s"] = time.time() - t0
    timings["total_wall_s"] = time.time() - t_start
    hold = onnx_test["hold"]["all"]
    metrics = {
        "model": {"name": "quaydepth", "version": ex.VERSION, "file": "model/quaydepth.onnx",
                  "bytes": info["bytes"], "opset": info["opset"], "exporter": info["exporter"],
                  "params": params, "gmac_320x240": gmac, "r_max": ck["cfg"]["r_max"], "exported_arm": winner},
        "convention": ex.metadata(),
        "target": TARGET,
        "target_met": {"hold_abs_rel": hold["abs_rel"] <= TARGET["hold_abs_rel_max"],
                       "hold_delta1": hold["delta1"] >= TARGET["hold_delta1_min"]},
        "test_exported_onnx": onnx_test,
        "test_exported_onnx_without_workspace": onnx_no_workspace,
        "error_breakdown_test": breakdown,
        "ablation": {
            "selection": "lowest mean validation AbsRel over hold+bench (val seed 2000); ties -> l1",
            "validation": val_res, "validation_score": score, "winner": winner,
            "test": test_res,
            "arms": {n: {k: models[n][1].get(k) for k in ("steps", "wall_s", "threads", "world", "batch", "crop")}
                     for n in ("stage1", "l1", "cgan")},
        },
        "baselines_test": {"prior_only": baseline, "plane_prior_only": baseline_plane,
                           "simulated_sensor_where_valid": sensor},
        "latency": lat,
        "parity": {"max_abs_diff_torch_vs_ort_32_test_frames": parity, "fixture_max_abs_diff": fx["max_abs_diff"]},
        "threads": th, "plan": plan, "timings": timings,
        "data": {k: {"seed": v[0], "counts": {s: max(1, int(round(c * a.scale))) for s, c in v[1].items()},
                     "sensor_depth": v[2]} for k, v in a.splits.items()},
        "environment": {"torch": torch.__version__, "onnx": onnx.__version__,
                        "onnxruntime": __import__("onnxruntime").__version__, "numpy": np.__version__,
                        "cpus": os.cpu_count()},
        "figure": {"file": "model/samples.png", "bytes": os.path.getsize(fig)},
        "fixture": fx,
    }
    with open(os.path.join(a.out, "metrics.json"), "w") as fh:
        json.dump(metrics, fh, indent=1)
    from .card import write_card
    write_card(metrics, os.path.join(a.out, "MODEL_CARD.md"))
    log(f"done: hold AbsRel {hold['abs_rel']:.4f} delta1 {hold['delta1']:.4f}; "
        f"bench AbsRel {onnx_test['bench']['all']['abs_rel']:.4f}; total {timings['total_wall_s'] / 60:.1f} min")
