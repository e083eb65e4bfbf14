"""Spec files: reading TOML, the study's hash, loading a study with every case validated."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from .schema import (
    SpecError,
)
from .sweeps import (
    expand_spec,
)
from .validate import (
    validate_spec,
)


def spec_hash(data: dict) -> str:
    """SHA-256 of a raw spec's canonical JSON (what identifies a study's results)."""
    import hashlib

    return hashlib.sha256(json.dumps(data, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def read_spec_file(path) -> dict:
    """Read a TOML spec file into a raw dictionary (not validated)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SpecError(str(path), f"cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise SpecError(str(path), f"is not UTF-8 text (byte {exc.start}); TOML files are UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(str(path), f"not valid TOML ({exc})") from None


def load_study(path_or_data):
    """A study: ``(raw spec, cases)`` with every case validated (nothing is simulated).

    ``path_or_data`` is a TOML file path or a raw dictionary.  Each case is
    ``{"index", "params", "spec"}`` with ``spec`` validated by
    :func:`validate_spec`.
    """
    data = path_or_data if isinstance(path_or_data, dict) else read_spec_file(path_or_data)
    cases = expand_spec(data)
    out = []
    for c in cases:
        out.append({"index": c["index"], "params": c["params"], "spec": validate_spec(c["data"])})
    return data, out


def load_spec(path) -> dict:
    """Read and validate a TOML spec file.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML spec that sweeps nothing.

    Returns
    -------
    dict
        The validated spec (:func:`validate_spec`).

    Raises
    ------
    SpecError
        For a file that cannot be read or parsed, or an invalid spec.
    """
    data = read_spec_file(path)
    cases = expand_spec(data)
    if len(cases) != 1:
        raise SpecError("spec", f"sweeps {len(cases)} cases; load it with load_study()")
    return validate_spec(cases[0]["data"])
