"""Worst-case search: candidate evaluations per CPU second, the batched search against the one-candidate-at-a-time
evaluation of the scaled robust ZDA family (``rzda worst-case``), on the same case and detector in the same run.

A candidate evaluation is one attack simulated on the attacker's ``n_train`` runs (20) and the detector's statistic
judged against its twins'.  The reference is :mod:`rzda_compare.detector_aware`'s: one
:class:`~rzda_compare.detector_aware.ScaledZDA` per call.  The batched search evaluates a population of candidates
as one batch of runs (:meth:`~rzda_compare.attack_search.Searcher.score`): open-loop basis signals (one compiled
call), and the feedback attacks scaled per run (the controller steering's kernel, its copy of the PI compiled into
the loop).

Case 0 of ``studies/worst_case.toml`` (four-tank P+, 10 cm, 0.1 cm noise), detector ``nominal_residual``.

Usage: ``python benchmarks/bench_search.py [--population 16] [--repeat 3] [--quick]``.
"""

import argparse
import pathlib
import time

import numpy as np

from rzda_compare.attack_search import SCALES, Searcher, warm_starts
from rzda_compare.detector_aware import STEALTH_MARGIN, _Case, _family
from rzda_compare.study.cases import expand_cases
from rzda_compare.study.loop import build_loop

SPEC = pathlib.Path(__file__).resolve().parent.parent / "studies" / "worst_case.toml"


def best_of(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--n-train", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="2 candidates on 2 runs, once (CI: the code runs)")
    a = ap.parse_args(argv)
    P, R, repeat = (2, 2, 1) if a.quick else (a.population, a.n_train, a.repeat)
    _, cases = expand_cases(SPEC)
    lp = build_loop(cases[0].spec)
    entry = next(e for e in lp.detector_entries if e.label == "nominal_residual")
    old = _Case(lp, entry)
    train = np.arange(600, 600 + R)
    old.twin(train)
    member = _family(lp, 0.05, 1.0)
    t_old = best_of(lambda: old.evaluate(member, train, STEALTH_MARGIN), repeat)

    s = Searcher(lp, n_train=R)
    s.case(entry).twin(s.train)
    starts = {st.label: st for st in warm_starts(s, ("actuators", "sensors"))}
    factors = SCALES[:P] if P <= SCALES.size else np.geomspace(SCALES[0], SCALES[-1], P)
    rows = [("scaled robust ZDA, one candidate per call (rzda worst-case)", 1, t_old)]
    for label in ("robust ZDA", "steering +u1"):
        st = starts[label]
        s.score(st.make(factors[:1], R), 1, entry, STEALTH_MARGIN, 0.1)  # kernels built or loaded beforehand
        t = best_of(lambda st=st: s.score(st.make(factors, R), len(factors), entry, STEALTH_MARGIN, 0.1), repeat)
        kind = "feedback, one compiled call" if st.feedback else "basis signal, one compiled call"
        rows.append((f"{label}: {len(factors)} candidates per batch ({kind})", len(factors), t))
    print(f"four-tank, nominal_residual, {R} runs per candidate, best of {repeat} (CPU s)")
    print(f"{'evaluation':72s} {'s/batch':>8s} {'eval/s':>8s} {'ratio':>6s}")
    base = 1 / t_old
    for label, n, t in rows:
        print(f"{label:72s} {t:8.3f} {n / t:8.2f} {n / t / base:6.1f}x")


if __name__ == "__main__":
    main()
