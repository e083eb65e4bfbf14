"""The ``rzda`` command: ``rzda run SPEC --out DIR``, ``rzda report DIR``, ``rzda reproduce``, ``rzda list``,
``rzda plant NAME``.

Exit status: 0 success, 1 some case or detector failed (the others
completed), 2 invalid input (nothing simulated or written).
"""

from __future__ import annotations

from .commands import _c as _c
from .commands import _check_setpoint as _check_setpoint
from .commands import _declared_setpoint as _declared_setpoint
from .commands import _declared_words as _declared_words
from .commands import _positive_int as _positive_int
from .commands import _quote as _quote
from .commands import _setpoints as _setpoints
from .commands import cmd_fields as cmd_fields
from .commands import cmd_list as cmd_list
from .commands import cmd_plant as cmd_plant
from .commands import cmd_report as cmd_report
from .commands import cmd_run as cmd_run
from .commands import cmd_schema as cmd_schema
from .commands import plant_report as plant_report
from .parser import _Help as _Help
from .parser import _one_line as _one_line
from .parser import _Parser as _Parser
from .parser import _version as _version
from .parser import build_parser as build_parser
from .parser import main
from .reproduce import _override as _override
from .reproduce import _studies_dir as _studies_dir
from .reproduce import cmd_reproduce as cmd_reproduce
from .reproduce import reproduce as reproduce
from .tables import _ci as _ci
from .tables import _f1 as _f1
from .tables import _f2 as _f2
from .tables import _fmt as _fmt
from .tables import _print_detection as _print_detection
from .tables import _print_scenario as _print_scenario
from .tables import _print_study as _print_study
from .tables import _progress_mode as _progress_mode

__all__ = ["main"]
