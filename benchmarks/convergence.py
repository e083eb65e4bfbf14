"""Convergence of the sampled-data engine: does halving Ts or the RK4 sub-step move the indices?

Runs scenarios A and C (noise-free, so the comparison is not blurred by a
different noise realisation) at the default (Ts, n_sub) and with each halved,
and prints detection time, gamma and gamma over the attack window with the
relative change.  Usage: ``python benchmarks/convergence.py [--quick]``.
"""

from pathlib import Path

import rzda_compare as rc
from rzda_compare.study import run_scenario

STUDIES = Path(__file__).resolve().parent.parent / "studies"
GRID = [(1.0, 1), (0.5, 1), (0.25, 1), (0.25, 2), (0.125, 1)]
DEFAULT = (rc.DEFAULT_TS, rc.DEFAULT_N_SUB)

def indices(spec, Ts, n_sub):
    t = run_scenario(spec, Ts=Ts, n_sub=n_sub).table
    row = t[t.kind == "recovery_bias_aware"].iloc[0]
    att = t[t.kind == "attacked"].iloc[0]
    return {"detection_time": att.detection_time, "gamma": row.gamma,
            "gamma_attack_window": row.gamma_attack_window, "emptied_time": att.emptied_time}

def main():
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few seconds: scenario A at Ts = 1 s and 0.5 s")
    args = ap.parse_args()
    grid, default = (GRID[:2], GRID[0]) if args.quick else (GRID, DEFAULT)
    for name in ("paper_a",) if args.quick else ("paper_a", "paper_c"):
        spec = rc.load_spec(STUDIES / f"{name}.toml")
        res = {g: indices(spec, *g) for g in grid}
        ref = res[default]
        print(f"\n{name}: indices vs (Ts, n_sub); change relative to {default}")
        print(f"{'Ts':>6}{'n_sub':>6}{'det [s]':>10}{'gamma':>10}{'gamma_win':>11}{'empty [s]':>11}   max rel. change")
        for (Ts, n), v in res.items():
            rel = max(abs(v[k] - ref[k]) / abs(ref[k]) for k in ("detection_time", "gamma", "emptied_time"))
            print(f"{Ts:>6g}{n:>6d}{v['detection_time']:>10.2f}{v['gamma']:>10.5f}"
                  f"{v['gamma_attack_window']:>11.5f}{v['emptied_time']:>11.1f}   {100 * rel:.2f} %")

if __name__ == "__main__":
    main()
