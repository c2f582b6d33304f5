"""Opens a run.rrd of the twin with the official `rerun-sdk` package's `rerun` command, as a user
would: `rerun rrd verify` must load and interpret it, and `rerun rrd print -vv` must show its
timelines and entities."""
import subprocess
import sys
from pathlib import Path


def main(path: str) -> int:
    rerun = str(Path(sys.executable).parent / "rerun")
    subprocess.run([rerun, "rrd", "verify", path], check=True, capture_output=True, timeout=300)
    listing = subprocess.run([rerun, "rrd", "print", "-vv", path], check=True, capture_output=True, text=True, timeout=300).stdout
    for timeline in ("sim_time", "slot", "tour"):
        assert timeline in listing, f"timeline {timeline} missing"
    expected = [
        "/office/static", "/office/objects", "/log",
        "/st/robot", "/st/path", "/st/sweep", "/st/map", "/st/predicted", "/st/reachability", "/st/gain",
        "/so/robot", "/so/map", "/so/predicted", "/so/gain", "/metrics/error/st", "/metrics/error/so",
    ]
    missing = [e for e in expected if e not in listing]
    assert not missing, f"entities missing: {missing}"
    print(f"run.rrd: verified by `rerun rrd verify`; timelines sim_time, slot, tour and {len(expected)} entities present")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
