#!/usr/bin/env bash
# CI's resume check with the real viewer's tools: a 3-day small run uninterrupted, and the same
# run killed with SIGKILL at its first checkpoint (its second day) then resumed
# (`twin run --resume`); the two folders must be the same (tests/same_folders.sh: every file the
# same bytes but the wall clock, the Rerun recording the same by content with the official `rerun`).
# Usage: tests/resume.sh TWIN RERUN
set -euo pipefail
twin="$(realpath "$1")"; rerun="$(realpath "$2")"
cd "$(dirname "$0")/.."
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
sed 's/^days = 1$/days = 3/' recordings/small.toml > "$work/small3.toml"
"$twin" run --config "$work/small3.toml" --out "$work/whole" > /dev/null
"$twin" run --config "$work/small3.toml" --out "$work/cut" > /dev/null 2>&1 &
pid=$!
until [ -f "$work/cut/checkpoint.bin" ]; do
    kill -0 "$pid" 2> /dev/null || { echo "the run ended before its first checkpoint" >&2; exit 1; }
    sleep 0.001
done
kill -9 "$pid"; wait "$pid" 2> /dev/null || true
echo "killed at its checkpoint: $(ls "$work/cut" | tr '\n' ' ')"
"$twin" run --resume "$work/cut" | tail -1
tests/same_folders.sh "$work/whole" "$work/cut" "$rerun"
