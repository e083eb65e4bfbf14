"""Studies: spec -> cases -> tasks -> tables, resumable, on any back end.

A study spec (TOML) may sweep fields (see ``studies/README.md``).  It is
expanded into frozen :class:`Case` objects, one per point of the sweep
(:mod:`.cases`).  Each case's runs are cut into :class:`Task` blocks of at
most ``sim.block_runs`` runs; a task builds the case's loop
(:mod:`.loop`, the one place components are built), simulates its runs
once, batched, and reduces every detector's residuals to per-run numbers
(:mod:`.tasks`).  The folder layout and resume are in :mod:`.store`, the
runner in :mod:`.runner`.
"""

from .cases import Case, Task, expand_cases, plan_tasks
from .loop import Loop, build_loop
from .runner import StudyResult, run_studies, run_study
from .scenario import RECOVERY_BAND, ScenarioResult, load_traces, recovery_time, run_scenario, score_scenario, summarize
from .store import StudyError, StudyInterrupted
from .tables import finalize_case, summarize_detection
from .tasks import run_task

__all__ = ["Case", "Task", "StudyError", "StudyInterrupted", "expand_cases", "plan_tasks", "run_task",
           "finalize_case", "run_study", "run_studies", "StudyResult", "ScenarioResult", "run_scenario",
           "score_scenario", "summarize", "load_traces", "summarize_detection", "Loop", "build_loop", "recovery_time",
           "RECOVERY_BAND"]
