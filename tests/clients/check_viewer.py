"""Checks what a person sees in screenshots of the Rerun web viewer (tests/clients/screenshot_rrd.mjs)
of a run's recording with our blueprint: the 3D view (left) shows the office, the map's cells in
their colours and both robots; the plot (top right) has its lines; the log (bottom right) has rows
of text. Prints the counts each check is made on.

usage: check_viewer.py SHOT.png [SHOT.png ...]"""
import sys
from PIL import Image

# The colours our recording draws with (viewers/src/rerun_sink.rs).
OFFICE = (150, 150, 150)
OBJECTS = (80, 120, 220)
STATIC = (30, 180, 30)
PERIODIC = (230, 30, 30)
ST = (40, 110, 255)
SO = (255, 150, 0)


def near(p, c, tol):
    return all(abs(a - b) <= tol for a, b in zip(p[:3], c))


def region(img, x0, y0, x1, y1):
    w, h = img.size
    box = (int(x0 * w), int(y0 * h), int(x1 * w), int(y1 * h))
    return img.crop(box)


def count(img, colour, tol=45):
    return sum(1 for p in img.getdata() if near(p, colour, tol))


def saturated(p):
    mx, mn = max(p[:3]), min(p[:3])
    return mx > 90 and (mx - mn) > 0.45 * mx


def text_rows(img):
    """Rows of the image holding bright (text) pixels, grouped into lines."""
    w, h = img.size
    px = img.load()
    lit = [sum(1 for x in range(w) if sum(px[x, y][:3]) > 3 * 165) for y in range(h)]
    rows, inside = 0, False
    for n in lit:
        if n >= 6 and not inside:
            rows, inside = rows + 1, True
        elif n < 2:
            inside = False
    return rows, sum(lit)


def check(path):
    img = Image.open(path).convert("RGB")
    view3d = region(img, 0.0, 0.05, 0.58, 0.78)
    plot = region(img, 0.62, 0.05, 1.0, 0.40)
    log = region(img, 0.62, 0.44, 1.0, 0.78)
    c = {
        "office": count(view3d, OFFICE, 25),
        "static cells": count(view3d, STATIC),
        "periodic cells": count(view3d, PERIODIC),
        "ST robot": count(view3d, ST, 40),
        "SO robot": count(view3d, SO, 40),
        "plot line pixels": sum(1 for p in plot.getdata() if saturated(p)),
    }
    rows, lit = text_rows(log)
    c["log text rows"] = rows
    need = {"office": 2000, "static cells": 300, "ST robot": 20, "SO robot": 20, "plot line pixels": 150, "log text rows": 6}
    bad = [f"{k} {c[k]} < {v}" for k, v in need.items() if c[k] < v]
    print(f"{path}: " + ", ".join(f"{k} {v}" for k, v in c.items()) + ("" if not bad else "  FAILED: " + "; ".join(bad)))
    return not bad


ok = all([check(p) for p in sys.argv[1:]])
sys.exit(0 if ok else 1)
