"""The component field tables, derived from the declarations (``rzda fields``, ``studies/README.md``)."""

from __future__ import annotations

from ..registry import resolve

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
