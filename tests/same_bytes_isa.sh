#!/usr/bin/env bash
# The same bytes whatever the instruction set: the program built for the baseline x86-64 (SSE2)
# and for this machine's processor (`-C target-cpu=native`: AVX2, FMA, ...), each in its own
# target folder and without Rerun (the crates that decide results are all there), runs the small
# recording's config; both MCAP logs must be the golden bytes of recordings/small/run.mcap.
# Usage: tests/same_bytes_isa.sh TARGET_DIR
set -euo pipefail
cd "$(dirname "$0")/.."
target="$1"
for isa in x86-64 native; do
    RUSTFLAGS="-C target-cpu=$isa" cargo build --release --locked --no-default-features --bin twin \
        --target-dir "$target/isa-$isa" 2>&1 | grep -E "^(error|warning: unused)|Finished" || true
    out="$(mktemp -d)"
    "$target/isa-$isa/release/twin" run --config recordings/small.toml --logs mcap --out "$out" > /dev/null
    if ! cmp "$out/run.mcap" recordings/small/run.mcap; then
        echo "target-cpu=$isa: run.mcap is not the golden recording's bytes" >&2
        exit 1
    fi
    echo "target-cpu=$isa: run.mcap is the golden bytes ($(wc -c < "$out/run.mcap") bytes)"
    rm -rf "$out"
done
