#!/usr/bin/env bash
# The thread/batch settings comparison behind loadtest/README.md's "Settings" table:
# for each setting, the raw ceiling and the service's gRPC saturation (320x240 JPEG,
# closed loop at CONC, default 8), one server per setting, all on loopback.
#
#   loadtest/settings.sh                     the whole matrix (about 8 minutes on 2 cores)
#   loadtest/settings.sh "2 4 0 0 1"         one setting: threads batch delay_ms spin instances
#
# Appends to OUT/settings.csv (default docs/perf) and prints one line per setting.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=${OUT:-docs/perf}
CONC=${CONC:-8}
RUN=${RUN:---warmup 2 --window 3 --duration 30}
HTTP=127.0.0.1:18081
GRPC=127.0.0.1:15052
mkdir -p "$OUT"
ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$(scripts/fetch-onnxruntime.sh | tail -n 1)}
export ORT_DYLIB_PATH
LT=target/release/loadtest
[[ -x $LT && -x target/release/quaygrasp ]] || { echo "build first: cargo build --release -p quaygrasp -p loadtest" >&2; exit 1; }

# threads batch delay_ms spin(0|1|-) instances
# (spin "-" leaves QUAYGRASP_ORT_SPINNING unset: the build's default, off.)
MATRIX=${1:-"2 4 0 1 1
2 4 0 0 1
2 4 5 1 1
2 1 0 1 1
2 8 0 1 1
1 4 0 1 1
1 4 0 - 2
1 1 0 - 2"}

tp() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['throughput_rps'])" "$1"; }
p50() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['latency_ms']['p50'])" "$1"; }

echo "threads,batch,delay_ms,spin,instances,raw_fps,grpc_fps,ratio,grpc_p50_ms" >> "$OUT/settings.csv"
while read -r threads batch delay spin instances; do
    [[ -z $threads ]] && continue
    if [[ $spin == - ]]; then unset QUAYGRASP_ORT_SPINNING; else export QUAYGRASP_ORT_SPINNING=$spin; fi
    $LT --target raw --intra-threads "$threads" --instances "$instances" --batch "$batch" $RUN --json /tmp/settings_raw.json > /dev/null
    target/release/quaygrasp serve --http-addr "$HTTP" --grpc-addr "$GRPC" --max-batch-size "$batch" \
        --max-queue-delay-ms "$delay" --intra-op-threads "$threads" --instances "$instances" \
        > /tmp/settings_server.log 2>&1 &
    server=$!
    for _ in $(seq 1 600); do curl -sf "http://$HTTP/health/ready" >/dev/null 2>&1 && break; sleep 0.2; done
    $LT --target grpc --addr "$GRPC" --concurrency "$CONC" $RUN --json /tmp/settings_grpc.json > /dev/null
    kill -TERM "$server"; wait "$server" || true
    raw=$(tp /tmp/settings_raw.json); grpc=$(tp /tmp/settings_grpc.json); lat=$(p50 /tmp/settings_grpc.json)
    # The ratio is against the same sessions running the model alone, side by side.
    ratio=$(python3 -c "print(round($grpc/$raw, 3))")
    line="$threads,$batch,$delay,$spin,$instances,$raw,$grpc,$ratio,$lat"
    echo "$line" | tee -a "$OUT/settings.csv"
done <<< "$MATRIX"
