"""Case planning: a spec's sweep expanded into frozen cases, each cut into tasks of runs."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

from ..spec import load_study

__all__ = ["Case", "Task", "expand_cases", "plan_tasks"]


@dataclass(frozen=True)
class Case:
    """One point of a study's sweep: a validated spec without sweeps.

    ``params`` holds ``(field path, value label)`` pairs of the swept fields;
    ``case_id`` is a short hash of the case's spec.
    """

    index: int
    case_id: str
    params: tuple
    spec: dict = field(compare=False, hash=False)

    @property
    def n_eval(self):
        return int(self.spec["sim"]["n_runs"])

    @property
    def n_calibration(self):
        return int(self.spec["calibration"]["n_runs"]) if self.spec["detectors"] else 0


@dataclass(frozen=True)
class Task:
    """A block of one case's runs: ``part`` is ``"calibration"`` or ``"evaluation"``."""

    case: Case
    part: str
    block: int
    run_ids: tuple

    @property
    def key(self):
        return f"{self.case.case_id}/{self.part}-{self.block:04d}"


def expand_cases(data_or_path) -> tuple[dict, list[Case]]:
    """``(raw spec, cases)``: every case validated (components resolved, parameters checked) before anything runs."""
    raw, cases = load_study(data_or_path)
    out = []
    for c in cases:
        cid = hashlib.sha256(json.dumps(c["spec"], sort_keys=True, default=str).encode()).hexdigest()[:12]
        out.append(Case(index=c["index"], case_id=f"{c['index']:04d}-{cid}", params=tuple(c["params"].items()),
                        spec=c["spec"]))
    return raw, out


def plan_tasks(cases) -> list[Task]:
    """Cut every case into blocks of at most ``sim.block_runs`` runs.

    Evaluation runs have ids ``0 .. n_runs-1`` (each simulated attack-free
    and attacked with the same noise); calibration runs come after them.
    """
    tasks = []
    for c in cases:
        size = int(c.spec["sim"]["block_runs"])
        parts = [("evaluation", 0, c.n_eval)]
        if c.n_calibration:
            parts.append(("calibration", c.n_eval, c.n_eval + c.n_calibration))
        for part, lo, hi in parts:
            for j, start in enumerate(range(lo, hi, size)):
                tasks.append(Task(case=c, part=part, block=j, run_ids=tuple(range(start, min(start + size, hi)))))
    return tasks
