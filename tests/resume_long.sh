#!/usr/bin/env bash
# A long run killed by SIGKILL after a late checkpoint, resumed, against the run uninterrupted:
# every file but timings.json the same bytes. Not in CI (two runs of DAYS days: about 8 minutes
# here for 35). Usage: tests/resume_long.sh TWIN_BINARY [DAYS] [KILL_AFTER_DAY] [DIR]
# LOGS=mcap (default none) gives the runs that log; WHOLE=DIR compares with an uninterrupted run
# already made (the same command and days) instead of making one; ACTIVITY=witham-july (default
# generated; witham-july: the real week) sets the activity.
set -euo pipefail
twin="$1"
days="${2:-35}"
kill_day="${3:-30}"
dir="${4:-$(mktemp -d)}"
args=(run --seed 1 --days "$days" --activity "${ACTIVITY:-generated}" --logs "${LOGS:-none}")
rm -rf "$dir/killed"
whole="${WHOLE:-$dir/whole}"
if [ -z "${WHOLE:-}" ]; then
    rm -rf "$whole"
    "$twin" "${args[@]}" --out "$whole" > "$dir/whole.log" 2>&1
fi
"$twin" "${args[@]}" --out "$dir/killed" > "$dir/killed.log" 2>&1 &
pid=$!
# The day a checkpoint starts (postcard after the 24-byte header: three strings, then the varints
# view_stride, every_slots, slot and day).
checkpoint_day() {
    python3 - "$1" <<'PY'
import sys
b = open(sys.argv[1], 'rb').read()
p = 24
def varint():
    global p
    r = s = 0
    while True:
        x = b[p]; p += 1; r |= (x & 0x7f) << s; s += 7
        if x < 0x80:
            return r
for _ in range(3):
    n = varint(); p += n
for _ in range(3):
    varint()
print(varint())
PY
}
while true; do
    if [ -f "$dir/killed/checkpoint.bin" ]; then
        d=$(checkpoint_day "$dir/killed/checkpoint.bin" 2>/dev/null || echo 0)
        [ "${d:-0}" -ge "$kill_day" ] && break
    fi
    kill -0 "$pid" 2> /dev/null || { echo "the run ended before day $kill_day" >&2; exit 1; }
    sleep 1
done
kill -9 "$pid"
wait "$pid" 2> /dev/null || true
echo "killed after the checkpoint of day $d: checkpoint.bin $(stat -c %s "$dir/killed/checkpoint.bin") bytes, records.bin $(stat -c %s "$dir/killed/records.bin") bytes"
/usr/bin/time -v "$twin" run --resume "$dir/killed" > "$dir/resumed.log" 2>&1
grep -E "Maximum resident|Elapsed" "$dir/resumed.log" || true
diff <(ls "$whole") <(ls "$dir/killed")
bad=0
for f in $(ls "$whole"); do
    [ "$f" = timings.json ] && continue
    cmp -s "$whole/$f" "$dir/killed/$f" || { echo "DIFFERENT: $f"; bad=1; }
done
[ "$bad" = 0 ] && echo "resumed after day $d of $days: every file the same as the run uninterrupted"
exit "$bad"
