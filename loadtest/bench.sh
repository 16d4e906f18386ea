#!/usr/bin/env bash
# Reproduces loadtest/README.md's results on this machine, in one run: the raw ONNX
# Runtime ceiling, then the service (quaygrasp serve on loopback) under a gRPC
# concurrency sweep, a lone request, open loop at 50% of saturation, HTTP, PlanStream,
# 640x480 and raw-RGB8 frames, and a soak at 80% with the server's RSS sampled.
#
#   loadtest/bench.sh                 everything (about 15 minutes on 2 cores)
#   QUICK=1 loadtest/bench.sh         shorter runs, no soak (SOAK=1 keeps it)
#
# Settings (environment): PROVIDER=cpu|cuda, THREADS (intra-op threads, default 1),
# INSTANCES (model sessions, default 2),
# BATCH (max batch size, default 1), DELAY (max queue delay ms, default 0),
# SPIN (QUAYGRASP_ORT_SPINNING 0|1; unset: the build's default, off), SOAK_S (default 300),
# OUT (default docs/perf), BATCHES (raw batch sweep, default "1,2,4,8").
# Writes OUT/*.json, OUT/results.csv and OUT/*.png; prints every figure.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

PROVIDER=${PROVIDER:-cpu}
THREADS=${THREADS:-1}
INSTANCES=${INSTANCES:-2}
BATCH=${BATCH:-1}
DELAY=${DELAY:-0}
SOAK_S=${SOAK_S:-300}
OUT=${OUT:-docs/perf}
BATCHES=${BATCHES:-1,2,4,8}
HTTP=127.0.0.1:18080
GRPC=127.0.0.1:15051
if [[ ${QUICK:-0} == 1 ]]; then
    RUN="--warmup 2 --window 3 --duration 30"
    OPEN_S=30
else
    RUN="--warmup 3 --window 5 --duration 60"
    OPEN_S=60
fi
if [[ -n ${SPIN:-} ]]; then
    export QUAYGRASP_ORT_SPINNING=$SPIN
fi
mkdir -p "$OUT"
if [[ -z ${ORT_DYLIB_PATH:-} ]]; then
    if [[ $PROVIDER == cuda ]]; then
        ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh --gpu | tail -n 1)"
    else
        ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh | tail -n 1)"
    fi
fi
export ORT_DYLIB_PATH

# One invocation, so both binaries share one feature-unified build of the crate.
cargo build --release --locked -p quaygrasp -p loadtest
LT=target/release/loadtest
CSV="$OUT/results.csv"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), provider $PROVIDER, threads $THREADS x $INSTANCES sessions, batch $BATCH, delay ${DELAY} ms, spin ${SPIN:-default}"

best() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['throughput_rps'])" "$1"; }

# 1. The ceiling: the model alone, same threads, at the service's batch size and a sweep.
$LT --target raw --provider "$PROVIDER" --intra-threads "$THREADS" --instances "$INSTANCES" --batch "$BATCHES" \
    $RUN --label "raw $PROVIDER t$THREADS x$INSTANCES" --json "$OUT/raw.json" --csv "$CSV"
# The ceiling is the best batch the service could form (any size up to its limit).
python3 - "$OUT/raw.json" "$BATCH" > "$OUT/raw_at_batch.txt" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])); b = int(sys.argv[2])
print(max(x["throughput_rps"] for x in r["sweep"] if x["batch"] <= b))
PY
RAW=$(cat "$OUT/raw_at_batch.txt")
if [[ -n ${SPIN:-} ]]; then
    # The ceiling with spinning on too (ONNX Runtime's own default): the service is compared with the better.
    QUAYGRASP_ORT_SPINNING=1 $LT --target raw --provider "$PROVIDER" --intra-threads "$THREADS" --instances "$INSTANCES" \
        --batch "$BATCH" $RUN --label "raw $PROVIDER t$THREADS spin on" \
        --json "$OUT/raw_default_spin.json" --csv "$CSV"
    RAW=$(python3 -c "import json,sys; print(max($RAW, json.load(open(sys.argv[1]))['throughput_rps']))" "$OUT/raw_default_spin.json")
fi

# 2. The service.
target/release/quaygrasp serve --http-addr "$HTTP" --grpc-addr "$GRPC" \
    --max-batch-size "$BATCH" --max-queue-delay-ms "$DELAY" --intra-op-threads "$THREADS" --instances "$INSTANCES" \
    --provider "$PROVIDER" --max-queue-size 64 > "$OUT/server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do
    curl -sf "http://$HTTP/health/ready" >/dev/null 2>&1 && break
    sleep 0.2
done
curl -sf "http://$HTTP/health/ready" >/dev/null
echo "server pid $SERVER ready; RSS after warm-up: $(grep VmRSS /proc/$SERVER/status)"

G="--target grpc --addr $GRPC --pid $SERVER --csv $CSV"
$LT $G --concurrency 1,2,4,8,16 $RUN --label "grpc unary 320x240 jpeg" --json "$OUT/grpc_sweep.json"
SAT=$(best "$OUT/grpc_sweep.json")
echo "saturation ${SAT} frames/s vs raw ${RAW} at batch $BATCH: ratio $(python3 -c "print(round($SAT/$RAW, 3))")"

# The lone request, then open loop at 50% of saturation (Poisson arrivals).
$LT $G --concurrency 1 $RUN --requests 600 --label "grpc lone 320x240 jpeg" --json "$OUT/grpc_lone.json"
HALF=$(python3 -c "print(round($SAT*0.5, 2))")
$LT $G --rate "$HALF" --warmup 3 --window 5 --duration "$OPEN_S" --full --label "grpc open 50%" --json "$OUT/grpc_open50.json"

# Other transports, sizes and encodings at concurrency 8.
$LT --target http --addr "$HTTP" --pid "$SERVER" --csv "$CSV" --concurrency 1,8 $RUN --label "http 320x240 jpeg" --json "$OUT/http.json"
$LT $G --stream --concurrency 8 $RUN --label "grpc stream 320x240 jpeg" --json "$OUT/grpc_stream.json"
$LT $G --concurrency 8 --size 640x480 $RUN --label "grpc unary 640x480 jpeg" --json "$OUT/grpc_640.json"
$LT $G --concurrency 8 --encoding rgb8 $RUN --label "grpc unary 320x240 rgb8" --json "$OUT/grpc_rgb8.json"
$LT $G --concurrency 8 --with-depth $RUN --label "grpc unary 320x240 jpeg+depth" --json "$OUT/grpc_fused.json"
echo "server peak RSS so far: $(grep VmHWM /proc/$SERVER/status)"

# Soak: open loop at 80% of saturation, RSS sampled every window.
if [[ ${SOAK:-$((1 - ${QUICK:-0}))} == 1 ]]; then
    EIGHTY=$(python3 -c "print(round($SAT*0.8, 2))")
    $LT $G --rate "$EIGHTY" --warmup 5 --window 10 --duration "$SOAK_S" --full --requests 1000000 \
        --label "grpc soak 80%" --json "$OUT/grpc_soak80.json"
fi

$LT --plot "$OUT/latency_vs_throughput.png" --label "QUAYGRASP 320X240 JPEG, $(nproc) CORES, $PROVIDER" \
    --from "$OUT/grpc_sweep.json" --from "$OUT/http.json" --from "$OUT/grpc_open50.json" --from "$OUT/raw.json"
kill -TERM "$SERVER"
wait "$SERVER" || true
trap - EXIT
echo "results in $OUT"
