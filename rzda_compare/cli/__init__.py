"""The ``rzda`` command: ``rzda run SPEC --out DIR``, ``rzda report DIR``, ``rzda reproduce``, ``rzda list``,
``rzda plant NAME``.

Exit status: 0 success, 1 some case or detector failed (the others
completed), 2 invalid input (nothing simulated or written).
"""

from __future__ import annotations

from .commands import cmd_fields as cmd_fields
from .commands import cmd_list as cmd_list
from .commands import cmd_plant as cmd_plant
from .commands import cmd_report as cmd_report
from .commands import cmd_run as cmd_run
from .commands import cmd_schema as cmd_schema
from .commands import plant_report as plant_report
from .parser import build_parser as build_parser
from .parser import main
from .reproduce import cmd_reproduce as cmd_reproduce
from .reproduce import reproduce as reproduce

__all__ = ["main"]
