#!/usr/bin/env bash
# A live run seen in Rerun viewers, as a user watches one (rerun-sdk's `rerun`, Debian's Chromium):
#  1. `rerun --serve-web` (a gRPC proxy and the web viewer) started first, the web viewer opened on
#     it in headless Chromium; then `twin run --connect` streams a day of the office there; screenshots
#     while the run goes and after it (live_viewer.mjs), checked by check_live.py.
#  2. `rerun --save` as the receiving end (a gRPC proxy writing what it receives): what it got is
#     the small run's `run.rrd` (same_rrd.sh: both compacted, then `rerun rrd compare --unordered`).
#  3. `twin run --serve`: the twin serves the web viewer itself; the address it prints, opened in
#     Chromium, shows the small run.
# usage: live_viewer.sh TWIN CONFIG OUT_DIR NODE_DIR
set -euo pipefail
twin="$1"; config="$2"; out="$3"; node_dir="$4"
here="$(cd "$(dirname "$0")" && pwd)"
rerun="$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/rerun"
python3_venv="$(dirname "$rerun")/python"
rm -rf "$out" && mkdir -p "$out"
cp "$here/live_viewer.mjs" "$here/chromium.mjs" "$node_dir/"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -- -"$p" 2>/dev/null || true; done; }
trap cleanup EXIT
wait_port() {
    for _ in $(seq 1 60); do
        if taken "$1"; then return 0; fi
        sleep 1
    done
    echo "nothing listens on port $1" >&2
    return 1
}

taken() { (exec 3<> "/dev/tcp/127.0.0.1/$1") 2> /dev/null; }
for p in 19091 19877 19878 19092 19879; do
    if taken "$p"; then echo "port $p is taken: another viewer is serving there" >&2; exit 1; fi
done

if [ -z "${SKIP_WATCH:-}" ]; then
echo "== 1. a web viewer (rerun --serve-web) watching twin run --connect"
web=19091; grpc=19877
setsid "$rerun" --serve-web --web-viewer-port "$web" --port "$grpc" --bind 127.0.0.1 > "$out/viewer.log" 2>&1 &
pids+=($!)
wait_port "$web"; wait_port "$grpc"
rm -f "$out/ready" "$out/done"
setsid node "$node_dir/live_viewer.mjs" "http://127.0.0.1:$web" "rerun+http://127.0.0.1:$grpc/proxy" "$out/shots" "$out/ready" "$out/done" > "$out/watch.log" 2>&1 &
watcher=$!; pids+=($watcher)
for _ in $(seq 1 180); do [ -e "$out/ready" ] && break; sleep 1; done
[ -e "$out/ready" ] || { cat "$out/watch.log"; echo "the web viewer never opened" >&2; exit 1; }
# The default week (about a minute here with the stream): long enough for several screenshots
# while it goes, a screenshot of software WebGL taking up to 30 s on two busy cores and the viewer
# drawing nothing in the first 15-20 s (one day, some 20 s, gave a single shot during the run,
# taken before the viewer drew; three days, some 40 s, a single one too).
"$twin" run --out "$out/connect" --connect "rerun+http://127.0.0.1:$grpc/proxy" > "$out/connect.log" 2>&1 \
    || { cat "$out/connect.log"; exit 1; }
touch "$out/done"
wait "$watcher" || { cat "$out/watch.log"; exit 1; }
cat "$out/watch.log"

"$python3_venv" "$here/check_live.py" "$out/shots"
fi

echo "== 2. what a viewer received is run.rrd (rerun --save as the receiving end)"
grpc2=19878
setsid "$rerun" --port "$grpc2" --bind 127.0.0.1 --save "$out/received.rrd" > "$out/save.log" 2>&1 &
saver=$!; pids+=($saver)
wait_port "$grpc2"
"$twin" run --config "$config" --out "$out/save" --connect "rerun+http://127.0.0.1:$grpc2/proxy" > "$out/save-run.log" 2>&1 \
    || { cat "$out/save-run.log"; exit 1; }
sleep 3
kill -INT -- -"$saver" 2> /dev/null || true
for _ in $(seq 1 30); do kill -0 "$saver" 2> /dev/null || break; sleep 1; done
"$here/same_rrd.sh" "$rerun" "$out/received.rrd" "$out/save/run.rrd" \
    || { echo "what the viewer received is not run.rrd" >&2; exit 1; }
echo "received.rrd ($(stat -c %s "$out/received.rrd") bytes) holds what run.rrd ($(stat -c %s "$out/save/run.rrd") bytes) holds"
# The comparison can fail: another run's recording (when part 1 ran) is not the same.
if [ -e "$out/connect/run.rrd" ] && "$here/same_rrd.sh" "$rerun" "$out/received.rrd" "$out/connect/run.rrd" 2> /dev/null; then
    echo "the comparison found two different runs the same" >&2; exit 1
fi

echo "== 3. twin run --serve: the twin's own web viewer"
web3=19092; grpc3=19879
setsid "$twin" run --config "$config" --out "$out/serve" --serve --grpc-port "$grpc3" --web-port "$web3" --serve-for 120 > "$out/serve.log" 2>&1 &
server=$!; pids+=($server)
for _ in $(seq 1 60); do grep -q "the Rerun web viewer: " "$out/serve.log" && break; sleep 1; done
address="$(grep -o 'the Rerun web viewer: [^ ]*' "$out/serve.log" | cut -d' ' -f5)"
[ -n "$address" ] || { cat "$out/serve.log"; echo "twin run --serve printed no address" >&2; exit 1; }
echo "twin run --serve printed $address"
rm -f "$out/ready3" "$out/done3"
setsid node "$node_dir/live_viewer.mjs" "$address" "" "$out/serve-shots" "$out/ready3" "$out/done3" > "$out/watch3.log" 2>&1 &
watcher=$!; pids+=($watcher)
for _ in $(seq 1 400); do grep -q "the run is over" "$out/serve.log" && break; sleep 1; done
grep -q "the run is over" "$out/serve.log" || { cat "$out/serve.log"; exit 1; }
for _ in $(seq 1 180); do [ -e "$out/ready3" ] && break; sleep 1; done
touch "$out/done3"
wait "$watcher" || { cat "$out/watch3.log"; exit 1; }
"$python3_venv" "$here/check_viewer.py" "$out/serve-shots/after.png"
kill -TERM "$server"
wait "$server" || { cat "$out/serve.log"; echo "twin run --serve did not stop cleanly on SIGTERM" >&2; exit 1; }
echo "twin run --serve stopped on SIGTERM"
