"""The conclusions, written from the tables: sentences on where each detector holds, what the attacks did, the
paper's claims scored.

Everything here is a pure function of stored study tables (a study's ``summary`` and ``scenario``
DataFrames and its spec); the report's first page and the README's generated blocks
(``docs/readme_results.py``) both call it, so the two cannot say different things.
"""

from .attacks import attack_matrix_rows, attack_sentences, attack_table, worst_case_sentences, worst_case_table
from .claims import CLAIM_TOLERANCE, claim_rows
from .lorden import lorden_table
from .minute import DEFINITION, minute_lines, needs_words, plant_table
from .sets import (
    best_per_set,
    change_labels,
    change_sentences,
    detector_sets,
    distinct_conditions,
    holds_table,
    information_table,
    set_order,
    study_changes,
    verdict_sentences,
)

__all__ = ["distinct_conditions", "holds_table", "detector_sets", "best_per_set", "set_order", "change_labels",
           "study_changes",
           "information_table", "change_sentences", "attack_table", "attack_matrix_rows", "attack_sentences",
           "worst_case_table", "worst_case_sentences", "verdict_sentences", "claim_rows", "CLAIM_TOLERANCE",
           "DEFINITION", "minute_lines", "needs_words", "plant_table", "lorden_table"]
