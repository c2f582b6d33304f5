#!/usr/bin/env bash
# Two output folders of the twin are the same: the same files, each the same bytes, but for the
# wall clock (each run's timings.json) and the engines' own output (a campaign's engine/); Rerun
# recordings compared by content (tests/clients/same_rrd.sh, with RERUN the official `rerun`
# command; without it they are left out, and said so).
# Usage: same_folders.sh A B [RERUN]; prints what it compared, exit 1 on the first difference.
set -euo pipefail
a="$1"; b="$2"; rerun="${3:-}"
here="$(cd "$(dirname "$0")" && pwd)"
list() { (cd "$1" && find . -type f ! -name timings.json ! -path './engine/*' | LC_ALL=C sort); }
if ! diff <(list "$a") <(list "$b") > /dev/null; then
    echo "$a and $b hold other files:" >&2
    diff <(list "$a") <(list "$b") | head -20 >&2
    exit 1
fi
n=0; r=0
while IFS= read -r f; do
    if [[ "$f" == *.rrd ]]; then
        if [ -n "$rerun" ]; then
            "$here/clients/same_rrd.sh" "$rerun" "$a/$f" "$b/$f"
            r=$((r + 1))
        fi
    elif ! cmp -s "$a/$f" "$b/$f"; then
        echo "$a/$f and $b/$f differ ($(cmp "$a/$f" "$b/$f" 2>&1 | head -1))" >&2
        exit 1
    fi
    n=$((n + 1))
done < <(list "$a")
echo "same: $a and $b, $n files ($r Rerun recordings by content$([ -z "$rerun" ] && echo ', not compared: no rerun command'))"
