"""End to end: data generation -> caches -> thread measurement -> stage 1 -> ablation arms ->
evaluation -> ONNX export -> latency -> samples.png -> Rust fixture -> metrics.json + MODEL_CARD.md.

Run from the repository root (model/train_all.sh does this):

    PYTHONPATH=model .venv/bin/python -m quaydepth.pipeline
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import torch

T_START = time.time()
PY = sys.executable


def log(msg):
    print(f"[{time.time() - T_START:7.1f}s] {msg}", flush=True)


# split -> (seed, count per scenario, sensor depth)
SPLITS = {"train": (1000, {"hold": 3000, "bench": 1500}, False),
          "val": (2000, {"hold": 150, "bench": 100}, False),
          "test": (3000, {"hold": 500, "bench": 500}, True)}


def generate(a, timings):
    t0 = time.time()
    for split, (seed, counts, sensor) in SPLITS.items():
        for scen, n in counts.items():
            n = max(1, int(round(n * a.scale)))
            out = os.path.join(a.data, f"{split}_{scen}")
            done = os.path.join(out, ".complete")
            if os.path.exists(done) and open(done).read().strip() == f"{n} {seed} {int(sensor)}":
                log(f"data {out}: {n} frames present, kept")
                continue
            shutil.rmtree(out, ignore_errors=True)
            cmd = a.sim.split() + ["sim", "--scenario", scen, "--count", str(n), "--seed", str(seed), "--out", out]
            if sensor:
                cmd.append("--sensor-depth")
            t = time.time()
            log("run: " + " ".join(cmd))
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            with open(done, "w") as fh:
                fh.write(f"{n} {seed} {int(sensor)}")
            log(f"data {out}: {n} frames in {time.time() - t:.0f}s")
    timings["data_generation_s"] = time.time() - t0


def cache(a, timings):
    from .data import build_cache
    t0 = time.time()
    for split, (seed, counts, sensor) in SPLITS.items():
        for scen in counts:
            src = os.path.join(a.data, f"{split}_{scen}")
            dst = os.path.join(a.data, "cache", f"{split}_{scen}")
            stamp = open(os.path.join(src, ".complete")).read()
            ok = os.path.join(dst, ".complete")
            if os.path.exists(ok) and open(ok).read() == stamp:
                continue
            shutil.rmtree(dst, ignore_errors=True)
            build_cache(src, dst, sensor=sensor, log=log, sim=a.sim)
            with open(ok, "w") as fh:
                fh.write(stamp)
    timings["decode_cache_s"] = time.time() - t0


def speed_run(threads, arm, steps, parallel=1):
    cmd = [PY, "-m", "quaydepth.speed", "--threads", str(threads), "--arm", arm, "--steps", str(steps)]
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=env) for _ in range(parallel)]
    outs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    return outs


def measure_threads(a, timings):
    """torch.set_num_threads: 1 vs 2 threads (one process), and 2 concurrent 1-thread processes."""
    t0 = time.time()
    steps = a.speed_steps
    one = speed_run(1, "l1", steps)[0]
    two = speed_run(2, "l1", steps)[0]
    par = speed_run(1, "l1", steps, parallel=2)
    par_gan = speed_run(1, "cgan", steps, parallel=2)  # both processes running the cGAN arm
    b = one["batch"]
    res = {
        "what": f"stage-1/L1 training step, batch {b}, crop {one['crop'][1]}x{one['crop'][0]}, median of {steps}",
        "one_thread_step_s": one["median_step_s"], "two_threads_step_s": two["median_step_s"],
        "two_procs_one_thread_step_s": [p["median_step_s"] for p in par],
        "cgan_two_procs_one_thread_step_s": [p["median_step_s"] for p in par_gan],
        "crops_per_s": {"1_thread": b / one["median_step_s"], "2_threads": b / two["median_step_s"],
                        "2_procs_x_1_thread": sum(b / p["median_step_s"] for p in par)},
    }
    res["stage1_threads"] = 2 if res["crops_per_s"]["2_threads"] > 1.1 * res["crops_per_s"]["1_thread"] else 1
    # data-parallel stage 1 (2 processes x 1 thread, gloo all-reduce: ~1 MB of gradients per step) when the
    # measured concurrent throughput beats the best single process by > 10 %
    best_single = max(res["crops_per_s"]["1_thread"], res["crops_per_s"]["2_threads"])
    res["stage1_world"] = 2 if res["crops_per_s"]["2_procs_x_1_thread"] > 1.1 * best_single else 1
    if res["stage1_world"] == 2:
        res["stage1_threads"] = 1
    res["stage2_parallel_arms"] = res["crops_per_s"]["2_procs_x_1_thread"] > res["crops_per_s"]["2_threads"]
    timings["thread_measurement_s"] = time.time() - t0
    log("threads: " + json.dumps(res))
    return res


def run_train(args, logfile):
    cmd = [PY, "-m", "quaydepth.train"] + [str(x) for x in args]
    log("run: " + " ".join(cmd[1:]) + f"  (log {logfile})")
    fh = open(logfile, "w")
    return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=dict(os.environ)), fh


def wait(procs):
    """Waits for all; if one fails, stops the others (a data-parallel peer would block forever)."""
    while True:
        codes = [p.poll() for p, _ in procs]
        bad = [(c, fh) for c, (_, fh) in zip(codes, procs) if c not in (None, 0)]
        if bad:
            for p, _ in procs:
                if p.poll() is None:
                    p.kill()
            raise SystemExit(f"training process failed (rc {bad[0][0]}); see {bad[0][1].name}")
        if all(c == 0 for c in codes):
            break
        time.sleep(2)
    for _, fh in procs:
        fh.close()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="data")
    ap.add_argument("--out", default="model")
    ap.add_argument("--fixture", default="tests/fixtures/depth_ref")
    ap.add_argument("--sim", default="target/release/quaygrasp")
    ap.add_argument("--scale", type=float, default=1.0, help="multiplies every split's frame count (smoke tests)")
    ap.add_argument("--total-minutes", type=float, default=80.0, help="wall-clock target for the whole run")
    ap.add_argument("--stage2-minutes", type=float, default=11.0, help="wall-clock budget of each ablation arm")
    ap.add_argument("--stage1-max-minutes", type=float, default=50.0)
    ap.add_argument("--reserve-minutes", type=float, default=6.0, help="kept for eval/export/fixture")
    ap.add_argument("--stage1-steps", type=int, default=0, help="fix the step count (else from the budget)")
    ap.add_argument("--stage2-steps", type=str, default="", help="'L1,CGAN' step counts (else from the budget)")
    ap.add_argument("--stage1-world", type=int, default=0, help="force 1 or 2 stage-1 processes (0: measured)")
    ap.add_argument("--speed-steps", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-train", action="store_true", help="reuse runs/ checkpoints (re-evaluate/export only)")
    a = ap.parse_args()
    a.splits = SPLITS
    runs = os.path.join(a.data, "runs")
    os.makedirs(runs, exist_ok=True)
    timings = {}
    log(f"quaydepth pipeline, torch {torch.__version__}, {os.cpu_count()} CPUs")
    generate(a, timings)
    cache(a, timings)
    th = measure_threads(a, timings) if not a.skip_train else None
    s1 = os.path.join(runs, "stage1.pt")
    arms = {"l1": os.path.join(runs, "arm_l1.pt"), "cgan": os.path.join(runs, "arm_cgan.pt")}
    plan = {}
    if not a.skip_train:
        # ---- stage 1 budget: what is left of the total target after stage 2 and the reserve
        elapsed = (time.time() - T_START) / 60
        par = th["stage2_parallel_arms"]
        s2_wall = a.stage2_minutes * (1 if par else 2)
        s1_min = min(a.stage1_max_minutes, a.total_minutes - elapsed - s2_wall - a.reserve_minutes)
        s1_min = max(s1_min, 5.0)
        world = a.stage1_world or th.get("stage1_world", 1)
        if world == 2:
            t1 = float(np.max(th["two_procs_one_thread_step_s"])) * 1.03  # + gradient all-reduce
        else:
            t1 = th["two_threads_step_s"] if th["stage1_threads"] == 2 else th["one_thread_step_s"]
        # the measurement runs on constant tensors; real batches add sampling cost (~8%)
        steps1 = a.stage1_steps or int(s1_min * 60 / (t1 * 1.08))
        plan["stage1"] = {"minutes_budget": s1_min, "steps": steps1, "threads": th["stage1_threads"],
                          "data_parallel_processes": world}
        log(f"stage 1 plan: {steps1} steps, {world} process(es) x {th['stage1_threads']} thread(s), "
            f"budget {s1_min:.1f} min")
        t0 = time.time()
        if os.path.exists(s1 + ".rendezvous"):
            os.remove(s1 + ".rendezvous")
        wait([run_train(["stage1", "--cache", os.path.join(a.data, "cache"), "--out", s1, "--steps", steps1,
                         "--threads", 1 if world > 1 else th["stage1_threads"], "--seed", a.seed,
                         "--world", world, "--rank", r,
                         "--max-seconds", int(s1_min * 60 * 1.15)],
                        os.path.join(runs, "stage1.log" if r == 0 else f"stage1_rank{r}.log"))
              for r in range(world)])
        timings["stage1_s"] = time.time() - t0
        # ---- stage 2: both arms from the same checkpoint, same data stream, same wall-clock budget
        if par:
            tl = float(np.mean(th["two_procs_one_thread_step_s"]))
            tg = float(np.mean(th["cgan_two_procs_one_thread_step_s"]))
            thr = 1
        else:
            tl = tg = None
            thr = 2
            tl2 = speed_run(2, "l1", a.speed_steps)[0]["median_step_s"]
            tg2 = speed_run(2, "cgan", a.speed_steps)[0]["median_step_s"]
            tl, tg = tl2, tg2
        if a.stage2_steps:
            sl, sg = (int(x) for x in a.stage2_steps.split(","))
        else:
            sl, sg = int(a.stage2_minutes * 60 / (tl * 1.08)), int(a.stage2_minutes * 60 / (tg * 1.08))
        plan["stage2"] = {"minutes_budget_per_arm": a.stage2_minutes, "parallel": par, "threads": thr,
                          "steps": {"l1": sl, "cgan": sg}, "measured_step_s": {"l1": tl, "cgan": tg}}
        log(f"stage 2 plan: {json.dumps(plan['stage2'])}")
        t0 = time.time()
        jobs = []
        for arm, steps in (("l1", sl), ("cgan", sg)):
            env_args = ["stage2", "--arm", arm, "--cache", os.path.join(a.data, "cache"), "--init", s1,
                        "--out", arms[arm], "--steps", steps, "--threads", thr, "--seed", a.seed + 1,
                        "--max-seconds", int(a.stage2_minutes * 60 * 1.15), "--log-every", 100]
            jobs.append(run_train(env_args, os.path.join(runs, f"arm_{arm}.log")))
            if not par:
                wait(jobs)
                jobs = []
        wait(jobs)
        timings["stage2_s"] = time.time() - t0
        json.dump({"plan": plan, "timings": timings, "threads": th}, open(os.path.join(runs, "plan.json"), "w"))
    else:
        prev = json.load(open(os.path.join(runs, "plan.json")))
        plan, th = prev["plan"], prev["threads"]
        timings = {**prev["timings"], **{k: v for k, v in timings.items() if k not in prev["timings"]}}
        timings["report_only_rerun"] = True
    from .report import finish
    finish(a, th, plan, timings, s1, arms, log, T_START)


if __name__ == "__main__":
    main()
