"""A study's worst cases by resource class (``rzda attack-search``): the search of
:mod:`rzda_compare.attack_search` for every case, resource class and detector, saved search by search so a killed
run resumes, as ``attack_search.csv``.

One row per case, resource class, knowledge and detector: the attack found (its start and factor, the evaluations
spent of the budget, the CPU seconds), its score on the case's evaluation runs against that detector, and the
linearised loop's bound beside it (:func:`~rzda_compare.attack_bounds.linearised_bound`: ``bound``, ``gain``,
``blind``).  With ``knowledge = "none"`` one search per case and class is scored against every detector.
"""

from __future__ import annotations

import json

import numpy as np

from .attack_search import CLASSES, KNOWLEDGE, Searcher, score_attack, search_attack
from .registry import allow_imports, modules_beside
from .study.integrity import record_in_manifest

__all__ = ["run_attack_search", "default_band"]


def default_band(lp):
    """The no-knowledge attacker's band on its readings: the noise's standard deviation, or 1e-3 of the outputs'
    range (a noise-free study)."""
    sigma = float(lp.noise.sigma)
    if sigma > 0:
        return sigma
    lo, hi = np.asarray(lp.plant.y_min, float), np.asarray(lp.plant.y_max, float)
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    return float(1e-3 * span.min())


def _item(item):
    """One search (a case, a class, a knowledge, a detector position or ``None`` for every detector): its rows."""
    case, resource_class, knowledge, position, out_file = item
    from .study.loop import build_loop

    spec = case.spec
    cfg = spec.attack_search
    entries = list(spec.detectors) if position is None else [spec.detectors[position]]
    head = {"case": case.index, "case_id": case.case_id, **dict(case.params), "resources": resource_class,
            "knows": knowledge}
    rows = []
    try:
        with allow_imports(case.imports), modules_beside(case.folder):
            lp = build_loop(spec)
            searcher = Searcher(lp, n_basis=int(cfg.n_basis), n_train=int(cfg.n_train))
            band = float(cfg.band) if cfg.band is not None else default_band(lp)
            common = dict(budget=int(cfg.budget), margin=float(cfg.margin), band=band, seed=int(cfg.seed))
            found = None
            if knowledge == "none":
                found = search_attack(searcher, resource_class, None, **common)
            for entry in entries:
                reason = lp.detector(entry).skip(lp.nominal)
                if reason:
                    rows.append({**head, "detector": entry.label, "status": "skipped", "error": reason})
                    continue
                f = found if found is not None else search_attack(searcher, resource_class, entry, **common)
                row = {**head, "detector": entry.label, "status": "ok", "error": "", "band": band,
                       **{k: v for k, v in f.items() if k != "attack"}, **score_attack(searcher, f, entry)}
                row["threshold"] = searcher.case(entry).threshold
                rows.append(row)
            rows = _bounds(lp, searcher, rows)
    except Exception as exc:  # a failed search is a row, not a crash
        rows = [{**head, "detector": e.label, "status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                for e in entries]
    tmp = out_file.with_suffix(".tmp")
    tmp.write_text(json.dumps(rows, default=float))
    tmp.replace(out_file)
    return rows


def run_attack_search(spec, out, *, jobs=1, detectors=None, progress=None):
    """The worst case of every resource class of ``[attack_search]`` against every detector of every case of a
    study: ``attack_search.csv`` in ``out`` (resumed from the searches saved in ``out/attack_search/``).

    Parameters
    ----------
    spec : path or dict
        The study spec.
    out : path
        Output folder (created); it may be the folder of the same spec's ``rzda run``.
    jobs : int
        Worker processes.
    detectors : sequence of str, optional
        Only these detector labels.
    progress : callable, optional
        Called with one line per finished search.

    Returns
    -------
    pandas.DataFrame
        One row per case, resource class, knowledge and detector.

    Raises
    ------
    SpecError
        For an invalid spec or an unknown detector label (nothing is written).
    StudyError
        For a folder that holds another spec's study or searches (nothing is written).
    """
    import pandas as pd

    from .detector_aware import open_search

    raw, cases, labels, out = open_search(spec, out, jobs, detectors, "attack_search")
    folder = out / "attack_search"
    todo, rows = [], []
    for case in cases:
        cfg = case.spec.attack_search
        positions = [i for i, d in enumerate(case.spec.detectors) if not detectors or d.label in detectors]
        for resource_class in cfg.classes:
            for knowledge in cfg.knowledge:
                for pos in ([None] if knowledge == "none" else positions):
                    tag = "all" if pos is None else f"{pos:02d}"
                    f = folder / f"{case.case_id}-{resource_class}-{knowledge}-{tag}.json"
                    if f.exists():
                        rows += [r for r in json.loads(f.read_text()) if not detectors or r["detector"] in detectors]
                    else:
                        todo.append((case, resource_class, knowledge, pos, f))
    todo.sort(key=lambda it: it[3] is not None)  # the searches of every detector at once first: the longest
    rows = _with_bounds(rows, cases, folder)  # searches saved before the bounds existed get theirs

    def done(new):
        rows.extend(r for r in new if not detectors or r["detector"] in detectors)
        if progress:
            for r in new:
                progress(_line(r, len(rows)))

    if jobs > 1 and len(todo) > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(jobs) as pool:
            for future in as_completed([pool.submit(_item, it) for it in todo]):
                done(future.result())
    else:
        for it in todo:
            done(_item(it))
    table = pd.DataFrame(rows)
    order = {lab: i for i, lab in enumerate(labels)}
    cls_order = {c: i for i, c in enumerate(CLASSES)}
    know_order = {k: i for i, k in enumerate(KNOWLEDGE)}
    table = table.sort_values(["case", "detector", "resources", "knows"], kind="stable", key=lambda c: c.map(
        {"detector": order, "resources": cls_order, "knows": know_order}[c.name]) if c.name != "case" else c)
    table = table.reset_index(drop=True)
    table.to_csv(out / "attack_search.csv", index=False)
    record_in_manifest(out, [out / "attack_search.csv"], {out / "attack_search.csv": len(table)})
    return table


def _bounds(lp, searcher, rows):
    """:func:`~rzda_compare.attack_bounds.linearised_bound` into each ok row (once per class and detector)."""
    from .attack_bounds import linearised_bound

    entries = {e.label: e for e in lp.detector_entries}
    done = {}
    for r in rows:
        if r.get("status") != "ok" or "bound" in r:
            continue
        key = (r["resources"], r["detector"])
        if key not in done:
            done[key] = linearised_bound(searcher, entries[r["detector"]], CLASSES[r["resources"]])
        r.update(done[key])
    return rows


def _with_bounds(rows, cases, folder):
    """Rows of saved searches without a bound get it (and their files are rewritten with it)."""
    from .study.loop import build_loop

    missing = {r["case_id"] for r in rows if r.get("status") == "ok" and "bound" not in r}
    if not missing:
        return rows
    by_id = {c.case_id: c for c in cases}
    for case_id in sorted(missing):
        case = by_id[case_id]
        with allow_imports(case.imports), modules_beside(case.folder):
            lp = build_loop(case.spec)
            searcher = Searcher(lp, n_basis=int(case.spec.attack_search.n_basis),
                                n_train=int(case.spec.attack_search.n_train))
            for f in sorted(folder.glob(f"{case_id}-*.json")):
                saved = _bounds(lp, searcher, json.loads(f.read_text()))
                tmp = f.with_suffix(".tmp")
                tmp.write_text(json.dumps(saved, default=float))
                tmp.replace(f)
    keep = {(r["case_id"], r["resources"], r["knows"], r["detector"]) for r in rows}
    out = []
    for f in sorted(folder.glob("*.json")):
        out += [r for r in json.loads(f.read_text())
                if (r["case_id"], r["resources"], r["knows"], r["detector"]) in keep]
    return out


def _line(row, i):
    what = f"case {row['case']} {row['detector']}, {row['resources']}, knows {row['knows']}"
    if row.get("status") != "ok":
        return f"[{i}] {what}: {row['status']} ({row.get('error', '')})"
    return (f"[{i}] {what}: {row.get('start') or 'nothing found'}, stealthy in {row['stealthy_rate']:.0%} of the runs, "
            f"damage {row['damage_median']:.3g} ({row['evaluations']} evaluations, {row['seconds']:.0f} s)")
