"""The package's structure: no import cycle between its modules (imports inside functions included)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "rzda_compare"


def _modules():
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _imports(name, path, mods):
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = pkg.split(".")[:len(pkg.split(".")) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else [])) if node.level else (node.module or "")
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in mods:
                t = t.rsplit(".", 1)[0] if "." in t else ""
            if t and t != name and not name.startswith(t + "."):  # a module's own packages are not its imports
                yield t


def _cycles(edges):
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in edges:
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle():
    mods = _modules()
    edges = {m: set(_imports(m, f, mods)) for m, f in mods.items()}
    assert "rzda_compare.base" in edges["rzda_compare.normal_form"]  # the finder sees the imports
    assert _cycles(edges) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _documented(section):
    names = set()
    for p in section:
        names.update(n.strip().lstrip("*") for n in p.name.split(","))
    return names


def test_every_exported_callable_documents_its_parameters_and_returns():
    """numpydoc sections on everything ``rzda_compare`` exports: each parameter of the signature under
    Parameters (a dataclass may list its fields under Attributes), and a function's Returns (or Yields)."""
    import dataclasses
    import inspect

    from numpydoc.docscrape import ClassDoc, FunctionDoc

    import rzda_compare as rc

    missing = []
    for name in rc.__all__:
        obj = getattr(rc, name)
        if inspect.ismodule(obj) or not callable(obj):
            continue
        try:
            params = [p.name for p in inspect.signature(obj).parameters.values() if p.name != "self"]
        except (TypeError, ValueError):
            params = []
        if inspect.isclass(obj):
            doc = ClassDoc(obj, config={"show_class_members": False})
            given = _documented(doc["Parameters"])
            if dataclasses.is_dataclass(obj):
                given |= _documented(doc["Attributes"])
        else:
            doc = FunctionDoc(obj)
            given = _documented(doc["Parameters"])
            if not (doc["Returns"] or doc["Yields"]):
                missing.append(f"{name}: no Returns")
        missing += [f"{name}({p}): not under Parameters" for p in params if p not in given]
    assert missing == []


def test_every_package_folder_is_installed():
    import tomllib

    root = Path(__file__).resolve().parent.parent
    declared = set(tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {".".join(p.parent.relative_to(root).parts) for p in (root / "rzda_compare").rglob("__init__.py")
               if "__pycache__" not in p.parts}
    assert folders - declared == set()  # a folder left out is missing from `pip install .`
