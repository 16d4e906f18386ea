#!/usr/bin/env bash
# One settings row in about two minutes: the raw ceiling (best batch up to the max), the
# server under a gRPC sweep, a lone request and open loop at 50 % of saturation.
#
#   loadtest/quick.sh THREADS MAX_BATCH [OUT]     (INST=sessions, CONC=sweep; defaults 1, 4,8,16)
#
# Prints: raw ceiling, saturation and their ratio, lone p50, open-loop p99 and its ratio.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
T=${1:-1}; B=${2:-4}; OUT=${3:-/tmp/perf_t$T}
mkdir -p $OUT
export ORT_DYLIB_PATH="$(scripts/fetch-onnxruntime.sh | tail -n 1)"
LT=target/release/loadtest
RUN="--warmup 2 --window 3 --duration 30"
$LT --target raw --intra-threads $T --instances ${INST:-1} --batch $(seq -s, 1 $B) $RUN --json $OUT/raw.json 2>&1 | grep -v "^render" | tail -2
target/release/quaygrasp serve --http-addr 127.0.0.1:18080 --grpc-addr 127.0.0.1:15051 --max-batch-size $B --intra-op-threads $T --instances ${INST:-1} --max-queue-size 64 > $OUT/server.log 2>&1 &
S=$!
trap 'kill $S 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do curl -sf http://127.0.0.1:18080/health/ready >/dev/null 2>&1 && break; sleep 0.2; done
G="--target grpc --addr 127.0.0.1:15051 --pid $S"
$LT $G --concurrency ${CONC:-4,8,16} $RUN --json $OUT/grpc_sweep.json 2>&1 | grep -v "^render" | tail -4
$LT $G --concurrency 1 $RUN --requests 400 --json $OUT/grpc_lone.json 2>&1 | tail -1
SAT=$(python3 -c "import json; print(json.load(open('$OUT/grpc_sweep.json'))['throughput_rps'])")
HALF=$(python3 -c "print(round($SAT*0.5, 2))")
$LT $G --rate $HALF --warmup 3 --window 5 --duration 30 --full --json $OUT/grpc_open50.json 2>&1 | tail -1
python3 - $OUT <<'PY'
import json,sys
o=sys.argv[1]; r=json.load(open(o+'/raw.json')); s=json.load(open(o+'/grpc_sweep.json')); l=json.load(open(o+'/grpc_lone.json')); op=json.load(open(o+'/grpc_open50.json'))
print(f"raw {r['throughput_rps']:.1f}  sat {s['throughput_rps']:.1f} (c{s['concurrency']}) ratio {s['throughput_rps']/max(x['throughput_rps'] for x in r['sweep']):.3f} rawbest {max(x['throughput_rps'] for x in r['sweep']):.1f}  lone p50 {l['latency_ms']['p50']:.1f}  open50 p99 {op['latency_ms']['p99']:.1f} ratio {op['latency_ms']['p99']/l['latency_ms']['p50']:.2f}  cpu {s.get('cpu')}")
PY
