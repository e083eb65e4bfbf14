"""Study specifications: TOML files validated into plain, typed dictionaries.

Every error names the field path and what is wrong, e.g.
``attack.onset: must be < attack.end (got 1000 >= 700)``.  Validation runs
before anything is simulated or written.
"""

from __future__ import annotations

from .components import DISTURBANCE_DURING as DISTURBANCE_DURING
from .components import PLANT_SCALED as PLANT_SCALED
from .components import (
    build,
    build_controller,
    build_plants,
    plant_models,
    reference_table,
)
from .fields import fields_markdown as fields_markdown
from .fields import sections_markdown
from .files import (
    load_spec,
    load_study,
    read_spec_file,
    spec_hash,
)
from .model import AttackSpec, Component, DisturbanceEntry, Entry, PlantModel, PlantSpec, Spec, json_schema
from .schema import CALIBRATION_POLICIES as CALIBRATION_POLICIES
from .schema import COMPONENT_DEFAULTS as COMPONENT_DEFAULTS
from .schema import FIXED_POLICIES as FIXED_POLICIES
from .schema import (
    SCHEMA,
    SECTIONS,
    SpecError,
    validate_sections,
)
from .sweeps import FIXED_LISTS as FIXED_LISTS
from .sweeps import MAX_CASES as MAX_CASES
from .sweeps import SCALAR_OR_PAIR as SCALAR_OR_PAIR
from .sweeps import SWEEPABLE_SECTIONS as SWEEPABLE_SECTIONS
from .sweeps import VECTOR_FIELDS as VECTOR_FIELDS
from .sweeps import expand_spec
from .sweeps import swept_columns as swept_columns
from .validate import validate_spec

__all__ = ["Spec", "json_schema", "SECTIONS", "sections_markdown", "validate_sections", "plant_models", "AttackSpec",
           "Component", "DisturbanceEntry", "Entry", "PlantModel", "PlantSpec",
           "SpecError", "load_spec", "validate_spec", "SCHEMA", "expand_spec", "load_study", "read_spec_file",
           "spec_hash", "build_plants", "build_controller", "build", "reference_table"]
