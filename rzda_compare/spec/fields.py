"""The component field tables, derived from the declarations (``rzda fields``, ``studies/README.md``)."""

from __future__ import annotations

from ..registry import resolve
from .schema import SECTIONS, Header, _constraint

# --- the component field tables, derived from the declarations --------------------------------------------

def _fmt_default(v):
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, str):
        return f'`"{v}"`'
    return f"`{v}`"


def fields_markdown() -> str:
    """Markdown tables of every registered component's parameters (``rzda fields``; in ``studies/README.md``)."""
    from ..registry import GROUPS, available

    where = {"plant": "`[plant]` `true` / `nominal` tables (beside `preset`)", "controller": "`[controller]`",
             "attack": "`[attack]`", "detector": "`params` of `[detector]` and `[[detectors]]`",
             "mitigator": "`params` of `[[mitigators]]`", "disturbance": "`params` of `[[disturbances]]`",
             "component": "`params` of `[[components]]`", "metric": "`params` of `[[metrics]]`"}
    out = []
    for group in GROUPS:
        for name in available(group):
            cls = resolve(group, name)
            table = cls.parameter_table() if group == "plant" else cls.declared_parameters()
            head = f"**{group} `{name}`** ({cls.__module__}.{cls.__name__}), in {where[group]}"
            if group == "plant":
                head += "; presets: " + ", ".join(f'`"{p}"`' for p in cls.presets)
            out.append(head)
            out.append("")
            if not table:
                out += ["no parameters", ""]
                continue
            out.append("| parameter | unit | default | constraint | meaning |")
            out.append("|---|---|---|---|---|")
            for pname, p in table.items():
                out.append(f"| `{pname}` | {p.unit} | {_fmt_default(p.default)} | {p.constraint()} | {p.doc} |")
            out.append("")
    return "\n".join(out).rstrip() + "\n"


def sections_markdown() -> str:
    """Markdown table of the framework sections' fields (in ``studies/README.md``), from the models.

    Returns
    -------
    str
        One table: field, unit, default, constraint, meaning.
    """
    out = ["| field | unit | default | constraint | meaning |", "|---|---|---|---|---|"]

    def rows(fields, prefix):
        for name, info in fields.items():
            bounds, _ = _constraint(info)
            words = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
            cons = ", ".join(f"{words[k]} {v:g}" for k, v in bounds.items())
            unit = (info.json_schema_extra or {}).get("unit", "") if isinstance(info.json_schema_extra, dict) else ""
            out.append(f"| `{prefix}{name}` | {unit} | {_fmt_default(info.default)} | {cons} | {info.description} |")

    rows(Header.model_fields, "")
    for section, model in SECTIONS.items():
        out.append(f"| **`[{section}]`** | | | | {model.__doc__.split(': ', 1)[-1]} |")
        rows(model.model_fields, "")
    return "\n".join(out) + "\n"
