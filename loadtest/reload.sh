#!/usr/bin/env bash
# Latency through model reloads: the server (default settings) under an open-loop
# gRPC load of RATE requests/s for 40 s, once untouched and once with a SIGHUP
# every 10 s (three reloads of model/quaydepth.onnx while it serves), so the two
# runs' tails compare. Prints requests, errors and latency for both.
#
#   loadtest/reload.sh [RATE] [OUT]          (RATE defaults to 40, about half of saturation here)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
RATE=${1:-40}; OUT=${2:-/tmp/reload}
mkdir -p "$OUT"
export ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh | tail -n 1)"
LT=target/release/loadtest
target/release/quaygrasp serve --http-addr 127.0.0.1:18090 --grpc-addr 127.0.0.1:15061 > "$OUT/server.log" 2>&1 &
S=$!
trap 'kill $S 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do curl -sf http://127.0.0.1:18090/health/ready >/dev/null 2>&1 && break; sleep 0.2; done
RUN="--target grpc --addr 127.0.0.1:15061 --pid $S --rate $RATE --warmup 3 --window 5 --duration 40 --full"
$LT $RUN --json "$OUT/steady.json" 2>&1 | tail -1
$LT $RUN --json "$OUT/reloading.json" 2>&1 | tail -1 &
L=$!
for _ in 1 2 3; do sleep 10; kill -HUP $S; done
wait $L
RELOADS=$(grep -c "model reloaded" "$OUT/server.log" || true)
python3 - "$OUT" "$RELOADS" <<'PY'
import json, sys
out, reloads = sys.argv[1], sys.argv[2]
for name in ("steady", "reloading"):
    r = json.load(open(f"{out}/{name}.json"))
    r = r.get("best", r)
    l = r["latency_ms"]
    print(f"{name:9s} ok {r['ok']}/{r['requests']} errors {sum(r['errors'].values())} "
          f"p50 {l['p50']:.1f} p99 {l['p99']:.1f} p99.9 {l['p999']:.1f} max {l['max']:.1f} ms")
print(f"reloads logged: {reloads}")
PY
