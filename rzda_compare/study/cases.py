"""Case planning: a spec's sweep expanded into frozen cases, each cut into tasks of runs."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from ..registry import imports_allowed, modules_beside
from ..spec import Spec, load_study
from ..spec.rules import MAX_SAMPLES

__all__ = ["Case", "Task", "expand_cases", "plan_tasks", "stage_tasks", "estimate_resources", "check_resources",
           "MAX_RUN_STEPS"]


@dataclass(frozen=True)
class Case:
    """One point of a study's sweep: a validated spec without sweeps.

    ``params`` holds ``(field path, value label)`` pairs of the swept fields;
    ``case_id`` is a short hash of the case's spec.
    """

    index: int
    case_id: str
    params: tuple
    spec: Spec = field(compare=False, hash=False)
    #: The study was expanded with imports allowed (``--allow-imports``): its tasks, in any process, may
    #: resolve the ``module:Class`` names its spec gives.
    imports: bool = field(default=False, compare=False, hash=False)
    #: The folder of the spec file, where its ``module:Class`` modules are looked for too (``None``: a table).
    folder: str | None = field(default=None, compare=False, hash=False)

    @property
    def n_eval(self):
        """Evaluation runs of the first stage (of every stage but the sequential design's later ones)."""
        return int(self.spec.sim.n_runs)

    @property
    def n_calibration(self):
        return int(self.spec.calibration.n_runs) if self.spec.detectors else 0

    @property
    def sequential(self):
        """Runs are added in stages until every detector's verdict is decided (``[sequential] max_runs``)."""
        return self.spec.sequential.max_runs is not None

    @property
    def n_eval_max(self):
        """The most evaluation runs the case can have: the cap of a sequential design, else :attr:`n_eval`."""
        return int(self.spec.sequential.max_runs) if self.sequential else self.n_eval

    def stages(self):
        """``[(first run, end)]`` of the evaluation runs of each stage: ``sim.n_runs``, then ``stage_runs`` more
        each, up to :attr:`n_eval_max`."""
        out, lo = [(0, self.n_eval)], self.n_eval
        step = int(self.spec.sequential.stage_runs or self.n_eval)
        while lo < self.n_eval_max:
            out.append((lo, min(lo + step, self.n_eval_max)))
            lo = out[-1][1]
        return out

    @property
    def decision_level(self):
        """The level of the intervals the verdict decides from: :data:`~rzda_compare.verdict.DECISION_LEVEL` for a
        fixed design; for a sequential one of ``K`` stages, ``1 - 2 ERROR_RATE / K`` at each stage (the error
        spent evenly over the looks, Bonferroni), so that a wrong decision at any look stays within
        :data:`~rzda_compare.verdict.ERROR_RATE`."""
        from ..verdict import DECISION_LEVEL, ERROR_RATE

        return 1.0 - 2.0 * ERROR_RATE / len(self.stages()) if self.sequential else DECISION_LEVEL


@dataclass(frozen=True)
class Task:
    """A block of one case's runs: ``part`` is ``"calibration"`` or ``"evaluation"``."""

    case: Case
    part: str
    block: int
    #: The runs of the block, a ``range`` (a plan of many blocks holds no tuple of ids per block).
    run_ids: range

    @property
    def key(self):
        return f"{self.case.case_id}/{self.part}-{self.block:04d}"


def expand_cases(data_or_path) -> tuple[dict, list[Case]]:
    """``(raw spec, cases)``: every case validated (components resolved, parameters checked, the
    resources estimated) before anything runs."""
    folder = str(Path(data_or_path).resolve().parent) if isinstance(data_or_path, (str, Path)) else None
    with modules_beside(folder):
        raw, cases = load_study(data_or_path)
    out = []
    for c in cases:
        cid = hashlib.sha256(json.dumps(_identity(c["spec"].model_dump()), sort_keys=True,
                                        default=str).encode()).hexdigest()[:12]
        out.append(Case(index=c["index"], case_id=f"{c['index']:04d}-{cid}", params=tuple(c["params"].items()),
                        spec=c["spec"], imports=imports_allowed(), folder=folder))
    check_resources(out)
    return raw, out


#: The most run-steps (runs x samples x sub-steps, summed over a study) a spec may ask for: about a
#: CPU-week at the engine's speed.  A bigger study is split into several specs.
MAX_RUN_STEPS = 1e12
#: The most tasks a study may be cut into (blocks of ``sim.block_runs`` runs); each is a file on disk and an
#: entry of the plan held in memory.
MAX_TASKS = 100_000
#: Bytes a row of ``results.csv`` takes in memory while a case's tables are built (about 40 columns).
ROW_BYTES = 400
#: Factor on the memory estimate for numpy's temporaries.  The estimate counts 8 bytes per recorded
#: number of every trace a task holds (the engine keeps 193 bytes per run-sample on the four-tank).
_SAFETY = 2.0


def _physical_memory():
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def _bytes_per_run_sample(case, dims):
    n_x, n_u, n_y, n_sig = dims
    per_trace = 8 * (2 * n_x + 2 * n_y + 5 * n_u + n_sig + 2)
    n_traces = 2 + len(case.spec.mitigators)
    detectors = 8 * 4 * n_u  # one detector's residual and statistic at a time
    return _SAFETY * (n_traces * per_trace + detectors)


def _fmt_bytes(b):
    for unit in ("B", "kB", "MB", "GB"):
        if b < 1000:
            return f"{b:.3g} {unit}"
        b /= 1000
    return f"{b:.3g} TB"


def estimate_resources(cases) -> list[dict]:
    """Per case: samples per run, runs per task, memory per task (an estimate, bytes) and run-steps."""
    from ..spec import build_plants

    dims = {}
    out = []
    for c in cases:
        key = json.dumps(c.spec.plant.model_dump(), sort_keys=True)
        if key not in dims:
            true, _ = build_plants(c.spec)
            dims[key] = (true.n_states, true.n_inputs, true.n_outputs, len(true.signal_list()))
        sim = c.spec.sim
        ratio = float(sim.horizon) / float(sim.Ts)
        if not ratio < MAX_SAMPLES:  # inf too: nothing below converts it to an integer
            from ..spec import SpecError

            raise SpecError("sim.Ts", f"gives {ratio:.4g} samples per run (sim.horizon {sim.horizon:g} s / "
                            f"sim.Ts {sim.Ts:g} s), more than the limit of {MAX_SAMPLES:.0e}; shorten sim.horizon "
                            "or raise sim.Ts")
        n = int(math.floor(ratio + 1e-9)) + 1
        n_eval = c.n_eval_max  # a sequential design is planned at its cap
        runs = min(int(sim.block_runs), max(c.n_eval, c.n_calibration))
        kinds = 2 + len(c.spec.mitigators)
        size = int(sim.block_runs)
        tasks = sum(-(-(hi - lo) // size) for lo, hi in c.stages()) + -(-c.n_calibration // size)
        rows = (2 * n_eval + c.n_calibration) * max(len(c.spec.detectors), 1)
        out.append({"samples": n, "runs_per_task": runs, "task_bytes": runs * n * _bytes_per_run_sample(c, dims[key]),
                    "run_bytes": n * _bytes_per_run_sample(c, dims[key]),
                    "run_steps": (n_eval * kinds + c.n_calibration) * n * int(sim.n_sub),
                    "tasks": tasks, "table_bytes": rows * ROW_BYTES})
    return out


def check_resources(cases, *, jobs=1, memory=None):
    """Refuse a study whose tasks cannot fit in memory or whose total work is beyond :data:`MAX_RUN_STEPS`.

    The message gives the estimate, the limit and the field to change.
    """
    from ..spec import SpecError

    memory = _physical_memory() if memory is None else memory
    est = estimate_resources(cases)
    for c, e in zip(cases, est, strict=True):
        if memory is None:
            break
        sim = c.spec.sim
        where = f" (case {c.index})" if len(cases) > 1 else ""
        if e["run_bytes"] > 0.5 * memory:
            raise SpecError("sim.Ts", f"one run of {e['samples']} samples (sim.horizon {sim.horizon:g} s / "
                            f"sim.Ts {sim.Ts:g} s) needs about {_fmt_bytes(e['run_bytes'])} of memory, more than "
                            f"half of this machine's {_fmt_bytes(memory)}{where}; raise sim.Ts or shorten sim.horizon")
        if jobs * e["task_bytes"] > 0.5 * memory:
            field = "sim.block_runs" if jobs == 1 else "--jobs"
            raise SpecError(field, f"{jobs} task(s) at once of {e['runs_per_task']} runs x {e['samples']} samples "
                            f"need about {_fmt_bytes(jobs * e['task_bytes'])} of memory, more than half of this "
                            f"machine's {_fmt_bytes(memory)}{where}; lower sim.block_runs (one run needs about "
                            f"{_fmt_bytes(e['run_bytes'])})" + (" or --jobs" if jobs > 1 else ""))
    n_tasks = sum(e["tasks"] for e in est)
    if n_tasks > MAX_TASKS:
        sim, cal = cases[0].spec.sim, cases[0].spec.calibration
        field = "sim.n_runs" if cases[0].n_eval >= cases[0].n_calibration else "calibration.n_runs"
        raise SpecError(field, f"the study would be cut into {n_tasks:,} tasks of at most sim.block_runs = "
                        f"{sim.block_runs} runs ({len(cases)} case(s), sim.n_runs {sim.n_runs}, calibration.n_runs "
                        f"{cal.n_runs}), more than the limit of {MAX_TASKS:,}; lower {field} or raise sim.block_runs")
    if memory is not None:
        worst = max(range(len(est)), key=lambda i: est[i]["table_bytes"])
        if est[worst]["table_bytes"] > 0.5 * memory:
            c = cases[worst]
            field = "sim.n_runs" if 2 * c.n_eval >= c.n_calibration else "calibration.n_runs"
            raise SpecError(field, f"the tables of one case ({2 * c.n_eval + c.n_calibration:,} runs x "
                            f"{max(len(c.spec.detectors), 1)} detector(s)) need about "
                            f"{_fmt_bytes(est[worst]['table_bytes'])} of memory, more than half of this machine's "
                            f"{_fmt_bytes(memory)}; lower sim.n_runs or calibration.n_runs")
    total = float(sum(e["run_steps"] for e in est))
    if total > MAX_RUN_STEPS:
        c = cases[0].spec
        kinds = 2 + len(c.mitigators)
        n_eval, n_cal = int(c.sim.n_runs) * kinds, cases[0].n_calibration
        if int(c.sim.n_sub) > 10:
            field = "sim.n_sub"
        elif est[0]["samples"] > 1e6:
            field = "sim.Ts"
        elif len(cases) > 1000 and est[0]["run_steps"] * 1000 < MAX_RUN_STEPS:
            field = "sweep"
        else:
            field = "calibration.n_runs" if n_cal > n_eval else "sim.n_runs"
        raise SpecError(field, f"the study asks for {total:.4g} run-steps (runs x samples x sub-steps over "
                        f"{len(cases)} case(s); sim.n_runs {c.sim.n_runs}, calibration.n_runs "
                        f"{c.calibration.n_runs}, sim.n_sub {c.sim.n_sub}, {est[0]['samples']} samples "
                        f"per run), more than the limit of {MAX_RUN_STEPS:.0e} (about a CPU-week); split it into "
                        "several studies")


def plan_tasks(cases) -> list[Task]:
    """Cut every case into blocks of at most ``sim.block_runs`` runs: its calibration runs and the evaluation runs
    of its first stage (:func:`stage_tasks` the later stages' of a sequential design).

    Evaluation runs have ids ``0 .. n_runs-1`` (each simulated attack-free
    and attacked with the same noise); calibration runs come after them, after the cap of a sequential design
    (so the stages never move them, nor the thresholds set on them).
    """
    tasks = []
    for c in cases:
        tasks += stage_tasks(c, 0)
        if c.n_calibration:
            size = int(c.spec.sim.block_runs)
            lo, hi = c.n_eval_max, c.n_eval_max + c.n_calibration
            tasks += [Task(case=c, part="calibration", block=j, run_ids=range(start, min(start + size, hi)))
                      for j, start in enumerate(range(lo, hi, size))]
    return tasks


def stage_tasks(case, stage) -> list[Task]:
    """The evaluation blocks of stage ``stage`` of ``case`` (:meth:`Case.stages`), numbered after the earlier
    stages' blocks."""
    size = int(case.spec.sim.block_runs)
    stages = case.stages()
    first = sum(-(-(hi - lo) // size) for lo, hi in stages[:stage])
    lo, hi = stages[stage]
    return [Task(case=case, part="evaluation", block=first + j, run_ids=range(start, min(start + size, hi)))
            for j, start in enumerate(range(lo, hi, size))]


def _identity(spec):
    """What names a case: its spec without ``sim.backend`` (both back ends compute the same case) and an unset
    ``sim.x0`` (the default start, as before the field existed), without
    ``calibration.campaign`` unless the case calibrates on it (no other policy reads it), and without
    ``worst_case`` and ``attack_search`` (the searches, which the study's tables do not read), and without an
    empty ``components`` or ``metrics`` (the default loop and scores, as before the sections existed), nor
    ``sequential`` for a fixed design, nor a parameter added since at the default that keeps the old behaviour
    (:data:`_ADDED_DEFAULTS`: a disturbance's ``role`` as a legitimate change, the robust ZDA's corrected
    ``form``)."""
    sim = {k: v for k, v in spec.get("sim", {}).items() if k != "backend" and not (k == "x0" and v is None)}
    cal = dict(spec.get("calibration", {}))
    if cal.get("policy") != "campaign":
        cal.pop("campaign", None)
    if cal.get("policy") != "rebaselined":
        cal.pop("pause", None)  # no other policy reads it
    # the searches' sections; no components or metrics: as before they existed
    drop = {"worst_case", "attack_search"} | {k for k in ("components", "metrics") if not spec.get(k)}
    if not (spec.get("sequential") or {}).get("max_runs"):
        drop.add("sequential")  # a fixed design: as before the section existed
    out = {**{k: v for k, v in spec.items() if k not in drop}, "sim": sim, "calibration": cal}
    if "disturbances" in out:
        out["disturbances"] = [{k: v for k, v in d.items() if _ADDED_DEFAULTS["disturbances"].get(k, ()) != v}
                               for d in out["disturbances"]]
    if isinstance(out.get("attack"), dict):
        out["attack"] = {k: v for k, v in out["attack"].items() if _ADDED_DEFAULTS["attack"].get(k, ()) != v}
    return out


#: Parameters added after studies were stored, at the default that keeps the old behaviour: left out of a case's
#: identity, so that stored cases stay valid (``{section: {key: default}}``).
_ADDED_DEFAULTS = {"disturbances": {"role": "change"}, "attack": {"form": "corrected"}}
