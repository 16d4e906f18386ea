#!/usr/bin/env bash
# GPU profile (issue 6): on a machine with an NVIDIA GPU, fetches the onnxruntime-gpu
# wheel (scripts/fetch-onnxruntime.sh --gpu), checks that the CUDA execution provider
# really loads (no silent CPU fallback), then runs
#   1. the raw ceiling with the CUDA EP over a batch-size sweep (1..32), and
#   2. the service (quaygrasp serve --provider cuda) under loadtest/bench.sh for each
#      max batch size in GPU_BATCHES,
# writing everything under docs/perf/gpu/ (JSON, CSV, PNG) and a summary table.
#
#   scripts/gpu-profile.sh                    full profile
#   QUICK=1 scripts/gpu-profile.sh            shorter runs, no soak
#   GPU_BATCHES="4 16" scripts/gpu-profile.sh
#
# Needs: cargo, an NVIDIA driver, and the CUDA 12 / cuDNN 9 libraries the
# onnxruntime-gpu 1.31.1 wheel links against: from the system, or installed from PyPI
# into .ort-gpu/cuda-libs (PIP_CUDA=1, the default, when no libcudnn.so.9 is found).
# Without network on the GPU machine, run scripts/fetch-onnxruntime.sh --gpu and this
# pip step where there is network and carry .ort-gpu/ over (both steps are idempotent).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

OUT_ROOT=${OUT_ROOT:-docs/perf/gpu}
GPU_BATCHES=${GPU_BATCHES:-1 4 8 16}
RAW_BATCHES=${RAW_BATCHES:-1,2,4,8,16,32}
THREADS=${THREADS:-2}
mkdir -p "$OUT_ROOT"

if ! command -v nvidia-smi >/dev/null || ! nvidia-smi -L >/dev/null 2>&1; then
    echo "gpu-profile.sh: no NVIDIA GPU visible (nvidia-smi); nothing to profile" >&2
    exit 1
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT_ROOT/gpu.txt"

# The CUDA libraries from PyPI, when the system has none: pip puts them under
# site-packages/nvidia/*/lib, which is added to LD_LIBRARY_PATH.
if [[ ${PIP_CUDA:-1} == 1 ]] && ! ldconfig -p 2>/dev/null | grep -q libcudnn.so.9; then
    python3 -m pip install --quiet --target .ort-gpu/cuda-libs \
        nvidia-cudnn-cu12 nvidia-cuda-runtime-cu12 nvidia-cublas-cu12 nvidia-cufft-cu12 nvidia-curand-cu12 >&2
    for d in .ort-gpu/cuda-libs/nvidia/*/lib; do
        LD_LIBRARY_PATH="$(pwd)/$d:${LD_LIBRARY_PATH:-}"
    done
    export LD_LIBRARY_PATH
fi

ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh --gpu | tail -n 1)"
export ORT_DYLIB_PATH
# One invocation, so both binaries share one feature-unified build of the crate.
cargo build --release --locked -p quaygrasp -p loadtest

# The CUDA EP must load: a fallback would profile the CPU and call it GPU.
target/release/loadtest --target raw --provider cuda --batch 1 --warmup 1 --window 1 --duration 3 \
    --json "$OUT_ROOT/probe.json" > "$OUT_ROOT/probe.log" 2>&1 || true
if ! grep -q "on cuda" "$OUT_ROOT/probe.log"; then
    echo "gpu-profile.sh: the CUDA execution provider did not load (see $OUT_ROOT/probe.log)" >&2
    exit 1
fi

# 1. Raw ceiling, batch sweep.
target/release/loadtest --target raw --provider cuda --intra-threads "$THREADS" --instances 1 --batch "$RAW_BATCHES" \
    --warmup 3 --window 5 --duration 60 --label "raw cuda" --json "$OUT_ROOT/raw_sweep.json" \
    --csv "$OUT_ROOT/results.csv"

# 2. The service at each max batch size (bench.sh runs its own raw point at that batch too).
for b in $GPU_BATCHES; do
    PROVIDER=cuda BATCH=$b THREADS=$THREADS INSTANCES=1 DELAY=${DELAY:-2} BATCHES=$b OUT="$OUT_ROOT/batch$b" \
        loadtest/bench.sh
done

python3 - "$OUT_ROOT" $GPU_BATCHES <<'PY' | tee "$OUT_ROOT/summary.md"
import json, os, sys
root, batches = sys.argv[1], sys.argv[2:]
raw = json.load(open(os.path.join(root, "raw_sweep.json")))
print("| raw CUDA batch | frames/s | p50 ms |\n|---|---|---|")
for r in raw["sweep"]:
    print(f"| {r['batch']} | {r['throughput_rps']:.1f} | {r['latency_ms']['p50']:.2f} |")
print("\n| service max batch | gRPC saturation frames/s | raw at that batch | ratio | lone p50 ms | open 50% p99 ms |\n|---|---|---|---|---|---|")
for b in batches:
    d = os.path.join(root, f"batch{b}")
    sat = json.load(open(os.path.join(d, "grpc_sweep.json")))["throughput_rps"]
    rawb = json.load(open(os.path.join(d, "raw.json")))["throughput_rps"]
    lone = json.load(open(os.path.join(d, "grpc_lone.json")))["latency_ms"]["p50"]
    half = json.load(open(os.path.join(d, "grpc_open50.json")))["latency_ms"]["p99"]
    print(f"| {b} | {sat:.1f} | {rawb:.1f} | {sat/rawb:.2f} | {lone:.2f} | {half:.2f} |")
PY
echo "GPU profile in $OUT_ROOT"
