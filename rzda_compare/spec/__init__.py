"""Study specifications: TOML files validated into plain, typed dictionaries.

Every error names the field path and what is wrong, e.g.
``attack.onset: must be < attack.end (got 1000 >= 700)``.  Validation runs
before anything is simulated or written.
"""

from __future__ import annotations

from .components import DISTURBANCE_DURING as DISTURBANCE_DURING
from .components import PLANT_SCALED as PLANT_SCALED
from .components import _kind_of as _kind_of
from .components import _plant_class as _plant_class
from .components import _plant_model as _plant_model
from .components import _validate_component as _validate_component
from .components import _validate_list as _validate_list
from .components import _validate_plant as _validate_plant
from .components import _with_plant_defaults as _with_plant_defaults
from .components import (
    build,
    build_controller,
    build_plants,
    plant_models,
    reference_table,
)
from .fields import _fmt_default as _fmt_default
from .fields import fields_markdown as fields_markdown
from .files import (
    load_spec,
    load_study,
    read_spec_file,
    spec_hash,
)
from .model import AttackSpec, Component, DisturbanceEntry, Entry, PlantModel, PlantSpec, Spec, json_schema
from .schema import _NUM as _NUM
from .schema import _TOP_KEYS as _TOP_KEYS
from .schema import CALIBRATION_POLICIES as CALIBRATION_POLICIES
from .schema import COMPONENT_DEFAULTS as COMPONENT_DEFAULTS
from .schema import (
    SCHEMA,
    SECTIONS,
    SpecError,
    sections_markdown,
    validate_sections,
)
from .sweeps import FIXED_LISTS as FIXED_LISTS
from .sweeps import MAX_CASES as MAX_CASES
from .sweeps import SCALAR_OR_PAIR as SCALAR_OR_PAIR
from .sweeps import SWEEPABLE_SECTIONS as SWEEPABLE_SECTIONS
from .sweeps import VECTOR_FIELDS as VECTOR_FIELDS
from .sweeps import _component_sweeps as _component_sweeps
from .sweeps import _find_sweeps as _find_sweeps
from .sweeps import _label as _label
from .sweeps import _param_sweep as _param_sweep
from .sweeps import _set as _set
from .sweeps import expand_spec
from .sweeps import swept_columns as swept_columns
from .validate import _PROBE_RECORD as _PROBE_RECORD
from .validate import _PROBE_RUNS as _PROBE_RUNS
from .validate import _PROBE_SAMPLES as _PROBE_SAMPLES
from .validate import _PROBED as _PROBED
from .validate import _STABILITY as _STABILITY
from .validate import _alarm_budget as _alarm_budget
from .validate import _check_disturbances as _check_disturbances
from .validate import _check_physics as _check_physics
from .validate import _check_stability as _check_stability
from .validate import _numbers as _numbers
from .validate import _probe_detectors as _probe_detectors
from .validate import validate_spec

__all__ = ["Spec", "json_schema", "SECTIONS", "sections_markdown", "validate_sections", "plant_models", "AttackSpec",
           "Component", "DisturbanceEntry", "Entry", "PlantModel", "PlantSpec",
           "SpecError", "load_spec", "validate_spec", "SCHEMA", "expand_spec", "load_study", "read_spec_file",
           "spec_hash", "build_plants", "build_controller", "build", "reference_table"]
