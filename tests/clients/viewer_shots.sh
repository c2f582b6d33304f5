#!/usr/bin/env bash
# Serves RUN.rrd with the Rerun web viewer (rerun-sdk's `rerun --serve-web`), and screenshots it in
# headless Chromium at three moments of the run (screenshot_rrd.mjs).
# usage: viewer_shots.sh RUN.rrd OUT_DIR NODE_DIR
set -euo pipefail
rrd="$1"; out="$2"; node_dir="$3"
here="$(cd "$(dirname "$0")" && pwd)"
web=19090; grpc=19876
if curl -s "http://127.0.0.1:$web/" > /dev/null; then
    echo "port $web is taken: another viewer is serving there" >&2
    exit 1
fi
cp "$here/screenshot_rrd.mjs" "$here/chromium.mjs" "$node_dir/"
# The web viewer (rerun 0.36.3's wasm) sometimes panics ("RuntimeError: unreachable") or stops
# taking typed times: screenshot_rrd.mjs then exits with status 3, and the server and the browser
# are started again, three times at most. Any other failure ends the check.
server=""
trap '[ -n "$server" ] && kill -- -$server 2>/dev/null || true' EXIT
for opening in 1 2 3; do
    # In its own process group: the `rerun` script starts the viewer's binary, and both must go.
    setsid .venv/bin/rerun --serve-web "$rrd" --web-viewer-port "$web" --port "$grpc" --bind 127.0.0.1 > "$out.server.log" 2>&1 &
    server=$!
    for _ in $(seq 1 60); do
        curl -sf "http://127.0.0.1:$web/" > /dev/null && break
        sleep 1
    done
    curl -sf "http://127.0.0.1:$web/" > /dev/null || { cat "$out.server.log"; echo "the web viewer did not start" >&2; exit 1; }
    # The small run is one day, Monday 8 January 2024 (the default calendar's first day): 10:00,
    # 15:00, and its end (23:45, the map's last digest), typed as the viewer's clock reads them.
    status=0
    node "$node_dir/screenshot_rrd.mjs" "http://127.0.0.1:$web" "rerun+http://127.0.0.1:$grpc/proxy" "$out" \
        morning=2024-01-08T10:00:00Z afternoon=2024-01-08T15:00:00Z end=2024-01-08T23:45:00Z || status=$?
    kill -- -$server 2>/dev/null || true
    wait "$server" 2>/dev/null || true
    server=""
    [ "$status" -eq 0 ] && exit 0
    [ "$status" -ne 3 ] && exit "$status"
    echo "opening $opening of the web viewer failed (above); it is started again" >&2
    # The ports free again before the next server.
    for _ in $(seq 1 30); do
        curl -s "http://127.0.0.1:$web/" > /dev/null || break
        sleep 1
    done
done
echo "the web viewer failed in three openings" >&2
exit 1
