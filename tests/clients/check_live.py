"""Checks what a person watching a live run saw (tests/clients/live_viewer.mjs): while the run was
still going, the web viewer already showed the office, a robot and the events' log (the entities
arrived live, not from a file afterwards), the view changed as the run went, and after the run it
showed what the recording's end shows (both robots, the map's cells, both error lines).

usage: check_live.py SHOTS_DIR"""
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from check_viewer import counts, differ  # noqa: E402


def main(folder):
    shots = json.loads((Path(folder) / "shots.json").read_text())
    during = [s for s in shots if s["running"]]
    ok = True
    live = []
    for s in shots:
        c = counts(s["file"])
        seen = c["office"] >= 2000 and max(c["ST robot"], c["SO robot"]) >= 20 and c["log text rows"] >= 3
        if s["running"] and seen:
            live.append(s)
        print(f"{s['file']} at {s['s']:.0f} s ({'during' if s['running'] else 'after'} the run): "
              + ", ".join(f"{k} {v}" for k, v in c.items()) + ("  [office, robot, log]" if seen else ""))
    if not live:
        print(f"FAILED: none of the {len(during)} screenshots taken during the run shows the office, a robot and the log")
        ok = False
    else:
        print(f"{len(live)} of {len(during)} screenshots taken during the run show the office, a robot and the log")
    if len(live) >= 2:
        d = differ(live[0]["file"], live[-1]["file"])
        print(f"the 3D view changed by {d:.2f} per channel between the first and the last of them")
        ok = ok and d > 0.3
    need = {"office": 2000, "static cells": 300, "ST robot": 20, "SO robot": 20, "ST error line": 150,
            "SO error line": 150, "log text rows": 6}
    # The shots taken once the viewer settled (older shot lists: the last shot alone); one of them
    # must show the recording's end.
    after = [s for s in shots if s.get("after")] or shots[-1:]
    misses = []
    for s in after:
        c = counts(s["file"])
        bad = [f"{k} {c[k]} < {v}" for k, v in need.items() if c[k] < v]
        if not bad:
            print(f"{s['file']} shows the recording's end")
            break
        misses.append(f"{s['file']}: {'; '.join(bad)}")
    else:
        print(f"FAILED after the run: {' / '.join(misses)}")
        ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
