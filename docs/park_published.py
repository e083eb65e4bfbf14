"""Read the curves of Park et al.'s published figures out of their PDFs (vector paths), into a CSV.

The figures of ``CDSL-GitHub/RobustZeroDynamicsAttack-Sim`` (``SIM_RZA_GitHub/*.pdf``, written by MATLAB from
``Power_system_RZA_m.m``) hold every plotted line as a PDF path.  This script maps each path from page
coordinates to data coordinates with the axes box (the frame drawn in gray) and the axis limits the script
sets (``axis([...])``), and names each line by its colour and the script's legend order.

Usage::

    python docs/park_published.py FOLDER [--out rzda_compare/hydro_turbine/park2019_published.csv]

``FOLDER`` holds the PDFs (e.g. extracted from a clone of the repository).  Only the standard library and numpy
are used.
"""

from __future__ import annotations

import argparse
import csv
import re
import zlib
from pathlib import Path

import numpy as np

#: figure -> (axis limits [t0, t1, y0, y1] of the script's axis() call, {stroke colour: series})
FIGURES = {
    "ZA_Freq_Uncertain": ([0, 115, -0.02, 0.02], {(0, 0, 0): "NU", (1, 0, 0): "SU", (0, 0, 1): "LU"}),
    "ZA_Valve_Uncertain": ([0, 115, -0.1, 1], {(0, 0, 0): "NU", (1, 0, 0): "SU", (0, 0, 1): "LU"}),
    "ZA_Attack_Uncertain": ([0, 115, -0.2, 1], {(0, 0.6, 0): "NU"}),
    "RZA_Freq_Uncertain": ([0, 115, -0.02, 0.02], {(0, 0, 0): "NU", (1, 0, 0): "SU", (0, 0, 1): "LU"}),
    "RZA_Valve_Uncertain": ([0, 115, -0.1, 1], {(0, 0, 0): "NU", (1, 0, 0): "SU", (0, 0, 1): "LU"}),
    "RZA_Attack_Uncertain": ([0, 115, -0.2, 1], {(0, 0, 0): "NU", (1, 0, 0): "SU", (0, 0, 1): "LU"}),
    "LU_RZA_tauVariation": ([0, 140, -0.02, 0.02], {(0, 0, 1): "tau=0.001", (0, 0.6, 0): "tau=0.005"}),
    "LU_RZA_Valve_tauVariation": ([0, 140, -0.1, 1], {(0, 0, 1): "tau=0.001", (0, 0.6, 0): "tau=0.005"}),
    "LU_Noisy": ([0, 115, -0.02, 0.02], {(0, 0, 1): "LU"}),
}

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TOKEN = re.compile(_NUM + r"|[A-Za-z'\"*]+|\[|\]|\(.*?\)|/[^\s/\[\]()]+")


def _content(path):
    data = Path(path).read_bytes()
    parts = []
    for raw in re.findall(rb"stream\r?\n(.*?)\r?\nendstream", data, re.S):
        try:
            parts.append(zlib.decompress(raw).decode("latin-1"))
        except zlib.error:
            continue
    return "\n".join(parts)


def strokes(path):
    """``[(colour, points (k, 2))]``: every stroked path of a PDF page, in page coordinates."""
    out, stack, ctm, colour, nums, subpaths, cur = [], [], np.eye(3), (0.0, 0.0, 0.0), [], [], []
    for tok in _TOKEN.findall(_content(path)):
        if re.fullmatch(_NUM, tok):
            nums.append(float(tok))
            continue
        if tok == "q":
            stack.append((ctm.copy(), colour))
        elif tok == "Q":
            ctm, colour = stack.pop()
        elif tok == "cm":
            a, b, c, d, e, f = nums[-6:]
            ctm = np.array([[a, b, 0], [c, d, 0], [e, f, 1]]) @ ctm
        elif tok == "RG":
            colour = tuple(round(v, 3) for v in nums[-3:])
        elif tok == "G":
            colour = (round(nums[-1], 3),) * 3
        elif tok == "m":
            if cur:
                subpaths.append(cur)
            cur = [(np.array([nums[-2], nums[-1], 1.0]) @ ctm)[:2]]
        elif tok == "l":
            cur.append((np.array([nums[-2], nums[-1], 1.0]) @ ctm)[:2])
        elif tok in ("S", "s"):
            if cur:
                subpaths.append(cur)
            out += [(colour, np.array(p)) for p in subpaths if len(p) > 1]
            subpaths, cur = [], []
        elif tok in ("n", "f", "F", "f*", "B", "b", "re", "W"):
            if tok != "W":
                subpaths, cur = [], []
        nums = []
    return out


def curves(path, limits, names):
    """``{series: (t, value)}`` of one figure in data coordinates."""
    paths = strokes(path)
    frame = np.concatenate([p for c, p in paths if c not in names])  # axes, ticks and grid, in gray
    x0, x1, y0, y1 = frame[:, 0].min(), frame[:, 0].max(), frame[:, 1].min(), frame[:, 1].max()
    t0, t1, v0, v1 = limits
    out = {}
    for colour, series in names.items():
        pts = [p for c, p in paths if c == colour]
        if not pts:
            raise ValueError(f"{Path(path).name}: no line of colour {colour} ({series})")
        p = np.concatenate(pts)
        t = t0 + (p[:, 0] - x0) / (x1 - x0) * (t1 - t0)
        v = v0 + (p[:, 1] - y0) / (y1 - y0) * (v1 - v0)
        order = np.argsort(t, kind="stable")
        out[series] = (t[order], v[order])
    return out


def _thin(t, v, n=400):
    """At most about ``2 n`` points: the first, the last, and the lowest and highest of each of ``n`` bins (a spike
    survives)."""
    if len(t) <= 2 * n:
        return t, v
    edges = np.linspace(0, len(t), n + 1).astype(int)
    keep = {0, len(t) - 1}
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b > a:
            keep.update((a + int(np.argmin(v[a:b])), a + int(np.argmax(v[a:b]))))
    keep = np.array(sorted(keep))
    return t[keep], v[keep]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "rzda_compare"
                    / "hydro_turbine" / "park2019_published.csv")
    args = ap.parse_args(argv)
    rows = []
    for fig, (limits, names) in FIGURES.items():
        for series, (t, v) in curves(args.folder / f"{fig}.pdf", limits, names).items():
            t, v = _thin(t, v)
            rows += [(fig, series, f"{a:.4f}", f"{b:.6g}") for a, b in zip(t, v, strict=True)]
    with open(args.out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["figure", "series", "t", "value"])
        w.writerows(rows)
    print(f"wrote {args.out} ({len(rows)} points of {len(FIGURES)} figures)")


if __name__ == "__main__":
    main()
