"""One implementation of each kernel (issue 21), checked on the package sources: a second copy of a
kernel is where the next bug comes from, so these fail when one comes back."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE_DIRS = [REPO / d for d in ("trumans_vision", "loaders", "renderers", "train")]


def _sources():
    for d in PACKAGE_DIRS:
        for p in sorted(d.rglob("*.py")):
            yield p, p.read_text()


def test_cli_decides_bad_input_by_error_class_not_source_lines():
    for p in (REPO / "trumans_vision" / "cli").rglob("*.py"):
        assert "linecache" not in p.read_text(), f"{p}: the CLI must not read source lines"


def test_no_docstring_cites_files_outside_the_repository():
    pat = re.compile(r"\.\./shared/|shared/formats/")
    bad = [str(p.relative_to(REPO)) for p, s in _sources() if pat.search(s)]
    assert not bad, f"cite docs/FORMATS.md instead of the shared design folder: {bad}"


def test_package_raises_no_plain_value_error():
    """User-input checks raise UsageError / DataError (the CLI maps exactly those); a plain ValueError
    would become a traceback."""
    bad = [f"{p.relative_to(REPO)}:{i + 1}" for p, s in _sources() for i, line in enumerate(s.splitlines())
           if re.search(r"\braise ValueError\b|\breturn ValueError\(", line)]
    assert not bad, bad


# --------------------------------------------------------------------------------------------------
# one body-model cache, one rest pelvis, one .npy header reader
# --------------------------------------------------------------------------------------------------
_BODY_CACHE = REPO / "trumans_vision" / "body" / "shared.py"
_NPY_HEADER = REPO / "trumans_vision" / "io" / "npy_header.py"


def _is_model_constructor(node) -> bool:
    """``BodyModel(...)``, ``smplx.SMPLX(...)`` / ``smplx.create(...)`` and the like."""
    import ast

    if not isinstance(node, ast.Call):
        return False
    f = node.func
    if isinstance(f, ast.Name):
        return f.id == "BodyModel"
    return (isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "smplx"
            and (f.attr == "create" or f.attr[:1].isupper()))


def _is_cache_decorator(node) -> bool:
    import ast

    d = node.func if isinstance(node, ast.Call) else node
    name = d.attr if isinstance(d, ast.Attribute) else getattr(d, "id", "")
    return name in ("lru_cache", "cache")


def _is_model(x, built: set) -> bool:
    """A new model, a name bound to one, or one passed through a call (``mark_shared(BodyModel(...))``)."""
    import ast

    return (_is_model_constructor(x) or (isinstance(x, ast.Name) and x.id in built)
            or (isinstance(x, ast.Call) and any(_is_model(a, built) for a in x.args)))


def _model_caches(tree) -> list[int]:
    """Lines where a body model is kept for later callers: a ``functools`` cached function that returns a
    newly built model, or a module-level dict that stores one."""
    import ast

    module_names = {t.id for n in tree.body if isinstance(n, (ast.Assign, ast.AnnAssign))
                    for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
    lines = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) and any(map(_is_cache_decorator,
                                                                               fn.decorator_list)):
            built = {t.id for n in ast.walk(fn) if isinstance(n, ast.Assign) and _is_model_constructor(n.value)
                     for t in n.targets if isinstance(t, ast.Name)}
            if any(isinstance(r, ast.Return) and r.value is not None and _is_model(r.value, built)
                   for r in ast.walk(fn)):
                lines.append(fn.lineno)
    for n in ast.walk(tree):
        if isinstance(n, ast.Assign) and _is_model_constructor(n.value):
            for t in n.targets:
                if isinstance(t, ast.Subscript) and isinstance(t.value, ast.Name) and t.value.id in module_names:
                    lines.append(n.lineno)
    return lines


def test_one_body_model_cache():
    """Every caller that only poses a model shares ``trumans_vision.body.shared_body_model``; a second
    cache would hand out models that a caller may move or train under the others' feet."""
    import ast

    bad = [f"{p.relative_to(REPO)}:{line}" for p, s in _sources() if p != _BODY_CACHE
           for line in _model_caches(ast.parse(s))]
    assert not bad, f"cache body models through trumans_vision.body.shared_body_model: {bad}"
    assert _model_caches(ast.parse(_BODY_CACHE.read_text())), "the shared cache itself is not recognised"


def test_one_rest_pelvis():
    """The rest pelvis of (type, gender, betas) is ``trumans_vision.body.rest_pelvis`` (numpy or batched
    torch); no second function computes it."""
    import ast

    bad = [f"{p.relative_to(REPO)}:{n.lineno} {n.name}" for p, s in _sources() if p != _BODY_CACHE
           for n in ast.walk(ast.parse(s)) if isinstance(n, ast.FunctionDef) and "rest_pelvis" in n.name]
    assert not bad, f"use trumans_vision.body.rest_pelvis: {bad}"


def test_one_npy_header_reader():
    """Only ``trumans_vision.io.npy_header`` reads ``.npy`` headers (format 1.0, 2.0 and 3.0): no other
    module tests the magic or calls numpy's header readers."""
    pat = re.compile(r"\\x93NUMPY|read_magic|read_array_header|_read_array_header")
    bad = [f"{p.relative_to(REPO)}:{i + 1}" for p, s in _sources() if p != _NPY_HEADER
           for i, line in enumerate(s.splitlines()) if pat.search(line)]
    assert not bad, f"use trumans_vision.io.npy_header: {bad}"
    assert pat.search(_NPY_HEADER.read_text())
