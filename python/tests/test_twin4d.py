"""twin4d against what `twin` itself says of the same map, and FreMEn on the vendored database.

The run is the 5-day ST map of `make map-clients` (target-clients/week, with the export's
counts in target-clients/export/export.txt); TWIN4D_RUN and TWIN4D_EXPORT point elsewhere.
"""

import json
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

import twin4d

ROOT = Path(__file__).resolve().parents[2]
RUN = Path(os.environ.get("TWIN4D_RUN", ROOT / "target-clients/week"))
EXPORT = Path(os.environ.get("TWIN4D_EXPORT", ROOT / "target-clients/export/export.txt"))
WW_JULY = ROOT / "twin/data/witham_wharf/ww_july.txt"
DAY_MS, HOUR_MS = 86_400_000, 3_600_000


def need_run():
    if not (RUN / "map_st.t4d").exists() or not EXPORT.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{RUN}: no run to test on under CI=true (make map-clients makes it)")
        pytest.skip(f"{RUN}: no run (make map-clients makes it)")


@pytest.fixture(scope="module")
def st():
    need_run()
    return twin4d.Map.open(str(RUN / "map_st.t4d"))


@pytest.fixture(scope="module")
def said():
    need_run()
    line = EXPORT.read_text().splitlines()[0]
    m = re.search(r"(\d+) cells observed, (\d+) predicted occupied at .*? \((\d+) periodic\)", line)
    return dict(zip(["observed", "occupied", "periodic"], map(int, m.groups())))


def test_the_clock_is_read():
    assert twin4d.parse_time("fri 15:00") == 4 * DAY_MS + 15 * HOUR_MS
    with pytest.raises(ValueError, match="is not a time"):
        twin4d.parse_time("fri 25:00")


def test_a_map_predicts_what_twin_exports(st, said):
    assert st.shape == (161, 121, 30) and math.isclose(st.resolution, 0.1)
    assert st.observed_cells == said["observed"]
    p = st.predict("fri 15:00")
    assert p.shape == st.shape and p.dtype == np.float32
    assert int((p > 0.5).sum()) == said["occupied"]
    assert p.min() >= 0.05 - 1e-6 and p.max() <= 0.95 + 1e-6
    idx, centres, prob, periodic = st.occupied("fri 15:00")
    assert idx.shape == (said["occupied"], 3) and centres.shape == idx.shape
    assert np.array_equal(p[idx[:, 0], idx[:, 1], idx[:, 2]], prob)
    assert int(periodic.sum()) == said["periodic"]
    ox, oy, oz = st.origin
    assert np.allclose(centres, np.array([ox, oy, oz]) + (idx + 0.5) * st.resolution)
    # The same map at another time predicts otherwise where cells are periodic.
    night = st.predict("fri 03:00")
    assert (night != p).any()


def test_a_periodic_cell_has_its_model_and_its_day(st):
    idx, _, _, periodic = st.occupied("fri 15:00")
    x, y, z = (int(v) for v in idx[np.argmax(periodic)])
    cell = st.cell(x, y, z)
    assert cell.index == (x, y, z) and cell.observations >= cell.occupied_observations > 0
    assert cell.components, "a periodic cell has a component"
    assert any(c.kept for c in cell.candidates)
    kept = {round(c.period_hours, 3) for c in cell.candidates if c.kept}
    assert kept == {round(c.period_hours, 3) for c in cell.components}
    t, pt = cell.series("mon 00:00", hours=24, step_minutes=60)
    assert len(t) == len(pt) == 25 and t[1] - t[0] == HOUR_MS
    assert np.allclose(cell.model.predict(list(t)), pt)
    assert pt.max() - pt.min() > 0.05, "a periodic cell's p(t) changes over the day"
    assert np.isclose(st.predict("fri 15:00")[x, y, z], cell.model.predict([twin4d.parse_time("fri 15:00")])[0], atol=1e-6)


def test_cells_never_seen_outside_and_damaged_files(st, tmp_path):
    assert st.cell(0, 0, st.shape[2] - 1) is None or st.cell(0, 0, st.shape[2] - 1).observations > 0
    with pytest.raises(IndexError, match="outside the grid"):
        st.cell(st.shape[0], 0, 0)
    bad = tmp_path / "cut.t4d"
    bad.write_bytes((RUN / "map_st.t4d").read_bytes()[:1000])
    with pytest.raises(ValueError, match="cut.t4d"):
        twin4d.Map.open(str(bad))
    with pytest.raises(OSError, match="absent.t4d"):
        twin4d.Map.open(str(tmp_path / "absent.t4d"))


def test_fremen_learns_a_workplace_of_the_real_database():
    rows = [list(map(int, l.split())) for l in WW_JULY.read_text().splitlines() if l.strip()]
    # 240 half-hours (Monday to Friday) × the database's 40 objects, each cell the object's
    # state (0: absent, k: at its k-th pose): the busiest object's presence as the series.
    present = np.array(rows) != 0
    col = int(present.sum(axis=0).argmax())
    states = present[:, col].astype(float)
    times = [i * 30 * 60_000 for i in range(len(states))]
    model = twin4d.fremen(times, list(states), periods="day", order=2)
    assert math.isclose(model.alpha0, states.mean())
    assert model.components and model.components[0].period_hours <= 24.0
    wed = 2 * DAY_MS
    at = model.predict([wed + 3 * HOUR_MS, wed + 11 * HOUR_MS])
    assert at[1] > at[0], f"busier at 11:00 than at 03:00 ({at})"
    # Learnt only on the mean (order 0), it predicts the mean.
    flat = twin4d.fremen(times, list(states), order=0)
    assert np.allclose(flat.predict(times[:3]), states.mean())
    with pytest.raises(ValueError):
        twin4d.fremen(times[:3], [0.0, 1.0], order=1)


def test_claims_are_the_summarys(st):
    summary = json.loads((RUN / "summary.json").read_text())
    claims = twin4d.claims(str(RUN / "summary.json"))
    assert [c.id for c in claims] == [c["id"] for c in summary["claims"]]
    for c, j in zip(claims, summary["claims"]):
        assert c.verdict == j["verdict"] and c.seeds == j["seeds"]
        assert (c.mean is None and j["ours"]["mean"] is None) or math.isclose(c.mean, j["ours"]["mean"])
