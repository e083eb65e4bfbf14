"""The report's visual language, defined once: colours, line styles and display names.

Every figure of :mod:`rzda_compare.plots` (and so every page of a report and
every figure in the README) takes its colours and words from here: one colour
and line style per run kind, per mitigator and per detector; display names
with units for the fields a study sweeps and the signals a trace holds.

Nothing here changes matplotlib's global state.  :func:`context` is a
``matplotlib.rc_context`` that the report (and anyone who wants the same
look) enters around the figures it makes.
"""

from __future__ import annotations

import re

__all__ = ["RC", "context", "RUN_KIND_STYLE", "MITIGATOR_STYLE", "DETECTOR_COLORS", "EVENT_COLORS",
           "FIELD_NAMES", "run_kind_style", "run_kind_name", "detector_name", "detector_colors", "field_name",
           "signal_label", "fmt", "fixed", "register_run_kinds"]

#: rc parameters of every report page (a light grid, small type for A4 landscape)
RC = {
    "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "xtick.labelsize": 8, "ytick.labelsize": 8,
    "legend.fontsize": 8, "legend.frameon": True, "legend.framealpha": 0.9, "legend.edgecolor": "0.85",
    "figure.titlesize": 12, "axes.grid": True, "grid.color": "0.9", "grid.linewidth": 0.6,
    "axes.edgecolor": "0.6", "axes.linewidth": 0.8, "axes.spines.top": False, "axes.spines.right": False,
    "axes.axisbelow": True, "lines.linewidth": 1.2, "font.family": "DejaVu Sans",
    "pdf.fonttype": 42, "svg.hashsalt": "rzda-compare",
    # unhinted text: the Agg renderer then measures text as wide as the PDF draws it (hinted, it measures
    # about 7 % narrower), so a table cell wrapped to fit on screen also fits in the PDF
    "text.hinting": "no_hinting",
}


def context():
    """``with style.context():`` figures made inside look like the report's; nothing global changes."""
    import matplotlib as mpl

    return mpl.rc_context(RC)


# --- run kinds and mitigators -----------------------------------------------------------------
#: colour, line style and display name of the run kinds every scenario has
RUN_KIND_STYLE = {
    "normal": {"color": "#555555", "ls": "-", "name": "attack-free"},
    "attacked": {"color": "#c8453c", "ls": "-", "name": "attacked, no recovery"},
}
#: colour, line style and display name of a mitigator by the spec's label (run kind ``recovery_<label>``):
#: empty in the framework; a plugin registers the labels its studies use (:func:`register_run_kinds`)
MITIGATOR_STYLE: dict = {}


def register_run_kinds(styles):
    """Give the mitigator labels of a plugin's studies their colour, line style and display name.

    Parameters
    ----------
    styles : dict
        ``{label: {"color", "ls", "name"}}``; a label already registered keeps its first style.
    """
    for label, st in styles.items():
        MITIGATOR_STYLE.setdefault(label, dict(st))


def _display_name(group, kind):
    """A registered component's ``display_name`` (its kind in words when it declares none)."""
    from .registry import RegistryError, resolve

    try:
        name = getattr(resolve(group, kind), "display_name", None)
    except (RegistryError, TypeError, ValueError):
        name = None
    if name:
        return name
    kind = str(kind)
    return kind.rpartition(":")[2] if ":" in kind else kind.replace("_", " ")  # module:Class: the class's name
_SPARE = ("#17becf", "#bcbd22", "#7f7f7f", "#8c564b", "#e377c2", "#9467bd")
_SPARE_LS = ("-", "--", "-.", ":")

#: colours of events marked on trace figures
EVENT_COLORS = {"attack": "#f2dede", "alarm": "#000000", "threshold": "#2a6fb0", "empty": "#000000",
                "saturation": "#444444", "reference": "#000000", "model": "#7f7f7f", "alpha": "#c51b7d",
                "paper": "#000000"}


def run_kind_style(kind):
    """``{"color", "ls", "name"}`` of a run kind (``normal``, ``attacked``, ``recovery_<label>``)."""
    if kind in RUN_KIND_STYLE:
        return RUN_KIND_STYLE[kind]
    label = str(kind).removeprefix("recovery_")
    if label in MITIGATOR_STYLE:
        return MITIGATOR_STYLE[label]
    k = sum(map(ord, label))  # a fixed colour per unknown label, the same on every page
    return {"color": _SPARE[k % len(_SPARE)], "ls": _SPARE_LS[k % len(_SPARE_LS)],
            "name": f"recovery, {label.replace('_', ' ')}"}


def run_kind_name(kind, mitigator_kinds=None):
    """Display name of a run kind; ``mitigator_kinds`` maps a spec label to its kind for unknown labels."""
    label = str(kind).removeprefix("recovery_")
    if kind in RUN_KIND_STYLE or label in MITIGATOR_STYLE:
        return run_kind_style(kind)["name"]
    mk = (mitigator_kinds or {}).get(label)
    if mk:
        return f"{_display_name('mitigator', mk)}, {label.replace('_', ' ')}"
    return run_kind_style(kind)["name"]


# --- detectors -------------------------------------------------------------------------------
#: one colour per built-in detector (tab10 order, the same on every page)
DETECTOR_COLORS = {
    "nominal_residual": "#1f77b4", "linear_zda_filter": "#ff7f0e", "linear_zda_filter/projection": "#2ca02c",
    "luenberger": "#d62728", "ukf": "#9467bd", "controller_replica": "#8c564b", "input_drift": "#e377c2",
    "data_driven": "#7f7f7f", "augmented_observer": "#bcbd22",
}
#: colours of detectors the table above does not know (dark, distinct from the built-ins)
_SPARE_DETECTORS = ("#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d",
                    "#31a354", "#756bb1")
def detector_name(name):
    """Display name of a detector entry: ``linear_zda_filter/projection`` -> ``linear ZDA filter, projection``.

    The longest registered detector kind the label starts with gives its class's ``display_name``.
    """
    from .registry import available

    text = str(name)
    base = next((b for b in sorted(available("detector"), key=len, reverse=True) if text.startswith(b)), None)
    if base is None:
        return text.replace("_", " ")
    rest = text[len(base):].lstrip("/ ")
    words = _display_name("detector", base)
    return (f"{words} {rest}" if rest.startswith("(") else f"{words}, {rest}") if rest else words


def detector_colors(names):
    """``{name: colour}``: a built-in detector keeps its colour everywhere; another name gets a spare colour
    chosen from its name (so it keeps it on every page), the next free one if that is taken on this page."""
    out = {n: DETECTOR_COLORS[n] for n in names if n in DETECTOR_COLORS}
    taken = set(out.values())
    for n in sorted(set(names) - set(out)):
        k = sum(map(ord, n)) % len(_SPARE_DETECTORS)
        for step in range(len(_SPARE_DETECTORS)):
            c = _SPARE_DETECTORS[(k + step) % len(_SPARE_DETECTORS)]
            if c not in taken or step == len(_SPARE_DETECTORS) - 1:
                break
        out[n] = c
        taken.add(c)
    return out


# --- fields and signals ------------------------------------------------------------------------
#: swept field -> (words, unit); ``{output}`` is the plant's output unit
FIELD_NAMES = {
    "calibration.policy": ("calibration", ""), "plant.mismatch": ("model mismatch", "-"),
    "design.point": ("design point", "{output}"), "reference": ("reference", ""),
    "reference.level": ("reference level", "{output}"), "noise.noise_std": ("noise standard deviation", "{output}"),
    "noise.noise_power": ("noise power", ""), "plant.true": ("true plant", ""),
    "plant.nominal": ("nominal model", ""), "attack.delta0": ("attack's initial offset", "{output}"),
    "attack.kind": ("attack", ""), "sim.Ts": ("sample time", "s"), "attack.onset": ("attack onset", "s"),
}


def field_name(field, output_unit="", spec=None, unit=True):
    """A swept field in words with its unit: ``noise.noise_std`` -> ``noise standard deviation [cm]``.

    A component's parameter is named by the entry's label (``disturbances[0].params.size`` ->
    ``inflow size``) when ``spec`` is given.
    """
    m = re.fullmatch(r"(disturbances|detectors|mitigators)\[(\d+)\]\.params\.(\w+)", str(field))
    if m:
        entries = (spec or {}).get(m.group(1), [])
        i = int(m.group(2))
        e = entries[i] if i < len(entries) and isinstance(entries[i], dict) else {}
        label = str(e.get("label", e.get("kind", m.group(1)))).replace("_", " ")
        p = _declared(m.group(1).removesuffix("s"), e.get("kind"), m.group(3))
        if p is None or len(p.doc) > 30:  # a long doc is no label: the parameter's name is
            return f"{label} {m.group(3)}".replace("_", " ") + (f" [{p.unit}]" if p and unit and p.unit else "")
        return f"{label}, {p.doc}" + (f" [{p.unit}]" if unit and p.unit else "")
    words, u = FIELD_NAMES.get(field, (str(field).replace("_", " ").replace(".", ": "), ""))
    u = u.replace("{output}", output_unit or "")
    return f"{words} [{u}]" if unit and u else words


def _declared(group, kind, name):
    """The declared :class:`~rzda_compare.base.Param` ``name`` of a registered component, or ``None``."""
    try:
        from .registry import resolve

        return resolve(group, kind, spec=True).declared_parameters().get(name)
    except Exception:  # noqa: BLE001 - an unknown kind or group: the field keeps its code name
        return None


def signal_label(name, unit, role=""):
    """``h3 [cm]``, or ``h3 [cm], not measured`` with a role."""
    text = f"{name} [{unit}]" if unit else str(name)
    return f"{text}, {role}" if role else text


def _rounded(v, exponent, missing):
    """``(text, None)`` for a value that is not a finite number, else ``(None, v)`` rounded half away from zero
    to a multiple of ``10**exponent(v)`` (its decimal form, as printed)."""
    from decimal import ROUND_HALF_UP, Decimal

    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v), None
    if f != f or f in (float("inf"), float("-inf")):
        return missing, None
    return None, Decimal(repr(f)).quantize(Decimal(1).scaleb(exponent(f)), rounding=ROUND_HALF_UP)


def fixed(v, nd=1, missing="-"):
    """``v`` with ``nd`` decimals, halves rounded away from zero as printed (``35.25`` -> ``35.3``).

    Every table the package prints or writes (terminal, report, README) rounds through this function or
    :func:`fmt`, so one number reads the same everywhere; Python's own ``format`` rounds the binary value
    (``f"{35.25:.1f}"`` is ``35.2``) and ``0.125`` and ``0.375`` the opposite ways.

    Examples
    --------
    >>> fixed(35.25), fixed(-0.05, 1), fixed(float("nan"))
    ('35.3', '-0.1', '-')
    """
    text, q = _rounded(v, lambda f: -nd, missing)
    return text if q is None else f"{q:.{nd}f}"


def fmt(v, nd=3, missing="-"):
    """A number for a table cell: ``-`` when undefined, else ``nd`` significant digits, halves rounded away
    from zero as printed (see :func:`fixed`).

    Examples
    --------
    >>> fmt(35.25), fmt(0.0125, 2), fmt(1234.5, 4), fmt(0.0)
    ('35.3', '0.013', '1235', '0')
    """
    import math

    text, q = _rounded(v, lambda f: math.floor(math.log10(abs(f))) - nd + 1 if f else 0, missing)
    return text if q is None else f"{float(q):.{nd}g}"
