"""Render the README's figures: pages of the reproduction report, made by the report's own functions.

Usage::

    rzda reproduce --out reports/reproduction
    rzda run studies/where_linear_fails_vdv.toml --out results/wlf_vdv --jobs 2
    python docs/make_figures.py reports/reproduction --vdv results/wlf_vdv [--out docs/figures]
    python docs/make_figures.py reports/reproduction --park results/park   # also Park et al.'s (park2019*)

Each figure is one page of :func:`rzda_compare.report.report_figures`, found by its page key (not its
number), written as PNG at 110 dpi without a timestamp.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rzda_compare.four_tank.paper import BEHNIA2025
from rzda_compare.report import report_figures

#: README file name -> page key of the reproduction report
PAGES = {
    "summary.png": "summary",
    "paper_a_upper_tanks.png": "paper_a/zero",
    "where_linear_fails.png": "where_linear_fails/verdict",
    "design_point_tradeoff.png": "detectors_at_design_point/tradeoff",
    "where_linear_fails_delays.png": "where_linear_fails/delays",
    "operating_points.png": "operating_points/axis:reference.level",
    "where_linear_fails_information.png": "where_linear_fails/information:commissioned",
}
TITLE = "rzda-compare: reproduction of Behnia et al. (2025)"
#: README file name -> page key of the report of Park et al.'s reproduction
PARK_PAGES = {"park2019_uncertainty.png": "park2019/park/uncertainty", "park2019_tau.png": "park2019_tau/park/tau"}


def _save(fig, path, dpi):
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    print(f"wrote {path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reproduction", type=Path, nargs="?", help="the folder `rzda reproduce --out` wrote (optional "
                    "with --park or --vdv: only those figures are written)")
    ap.add_argument("--vdv", type=Path, help="a folder of studies/where_linear_fails_vdv.toml (its verdict map)")
    ap.add_argument("--park", type=Path, help="a folder of park2019, park2019_tau and park2019_noisy (rzda run)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures")
    ap.add_argument("--dpi", type=float, default=110)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.reproduction is not None:
        pages = dict(report_figures([args.reproduction / n for n in BEHNIA2025.studies], title=TITLE, keys=True))
        missing = sorted(set(PAGES.values()) - set(pages))
        if missing:
            raise SystemExit(f"make_figures: the report has no page(s) {missing}")
        for name, key in PAGES.items():
            _save(pages[key], args.out / name, args.dpi)
    if args.vdv is not None:
        vdv = dict(report_figures([args.vdv], keys=True))
        key = next(k for k in vdv if k.endswith("/verdict"))
        _save(vdv[key], args.out / "where_linear_fails_vdv.png", args.dpi)
    if args.park is not None:
        from rzda_compare.hydro_turbine.park import PARK2019

        park = dict(report_figures([args.park / n for n in PARK2019.studies], keys=True, reproduction=PARK2019))
        for name, key in PARK_PAGES.items():
            _save(park[key], args.out / name, args.dpi)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
