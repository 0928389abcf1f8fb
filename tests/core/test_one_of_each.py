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


# ------------------------------------------------------------------------------- one face-to-pixel gather
_GATHER_HOME = REPO / "renderers" / "raster.py"          # renderers.interpolate and Fragments.face_rows
_SHAPE_ONLY = {"device", "shape", "dtype", "ndim", "dim", "numel", "max", "min", "any", "all"}


def _mentions_face_ids(node, tainted: set[str]) -> bool:
    """Does ``node`` compute with per-pixel face ids (``.face_id``, ``.face_rows``, a name bound to them)?
    Comparisons (masks such as ``face_id >= 0``) and shape / device queries do not count."""
    import ast

    if isinstance(node, ast.Compare):
        return False
    if isinstance(node, ast.Attribute):
        if node.attr in ("face_id", "face_rows"):
            return True
        if node.attr in _SHAPE_ONLY:
            return False
    if isinstance(node, ast.Name) and (node.id in tainted or node.id == "face_id"):
        return True
    return any(_mentions_face_ids(c, tainted) for c in ast.iter_child_nodes(node))


def _face_gathers(source: str) -> list[int]:
    """Lines where a function indexes something with per-pixel face ids by itself (a subscript, an
    ``index_select`` / ``gather`` / ``take*`` argument, or a ``face_rows`` call)."""
    import ast

    tree = ast.parse(source)
    hits = []
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        tainted: set[str] = set()
        for _ in range(4):                                   # names bound to face ids, transitively
            for node in ast.walk(fn):
                if isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)) and node.value is not None \
                        and _mentions_face_ids(node.value, tainted):
                    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                    tainted |= {n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)}
        for node in ast.walk(fn):
            if isinstance(node, ast.Subscript) and _mentions_face_ids(node.slice, tainted):
                hits.append(node.lineno)
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                name = node.func.attr
                if name == "face_rows" or (name in ("index_select", "gather", "take", "take_along_dim",
                                                    "take_along_axis", "index_copy_", "scatter")
                                           and any(_mentions_face_ids(a, tainted) for a in node.args)):
                    hits.append(node.lineno)
    return sorted(set(hits))


def test_the_face_gather_checker_finds_the_old_copies():
    """The checker below is not vacuous: the four copies the issue found are each flagged."""
    old = {
        "shading._face_gather": "def g(per_face, frags):\n    fid = frags.face_id\n"
                                "    idx = frags.face_rows(3)\n    return per_face.index_select(0, idx)\n",
        "texture.interpolate_corners": "def g(corner_attr, frags):\n    fid = frags.face_id\n"
                                       "    return corner_attr.to(fid.device)[fid.clamp(min=0)]\n",
        "texture.shade_albedo": "def g(frags, fc):\n    fid = frags.face_id\n    hit = fid >= 0\n"
                                "    f = fid.clamp(min=0).reshape(-1)\n    return fc.index_select(0, f)\n",
        "synthetic video": "def g(fr, fc, bg):\n    fid = fr.face_id\n"
                           "    return torch.where((fid >= 0)[..., None], fc[fid.clamp_min(0)], bg)\n",
        "check body views": "def g(frags, lam):\n    fid = frags.face_id.numpy()\n"
                            "    return np.where(fid >= 0, lam[np.maximum(fid, 0)], 0.0)\n",
    }
    for name, src in old.items():
        assert _face_gathers(src), name
    masks = ("def g(frags, a, b):\n    fid = frags.face_id\n    dev = fid.device\n"
             "    return a[fid >= 0], b[frags.mask], a.to(dev)\n")
    assert not _face_gathers(masks)


def test_one_face_to_pixel_gather():
    """Per-pixel values of per-face (or per-vertex, per-corner) data come from ``renderers.interpolate``
    only: no other module of the package indexes ``face_id`` into per-face values by itself."""
    bad = [f"{p.relative_to(REPO)}:{line}" for p, s in _sources() if p != _GATHER_HOME for line in _face_gathers(s)]
    assert not bad, f"use trumans_vision.renderers.interpolate(..., per='face'|'corner'|'vertex'): {bad}"
    from trumans_vision.renderers import interpolate
    from trumans_vision.renderers.raster import interpolate as home

    assert interpolate is home


def test_the_soup_order_is_written_once():
    """The order of a frame's triangle soup (scene, present objects, body) is written in
    ``renderers/scene.py``'s ``SoupLayout`` only: reading which objects are present (``.present[``,
    ``zip(..., present)``) happens in one function of the renderers, ``SegmentScene.layout``."""
    import ast

    readers = []
    for p in sorted((REPO / "renderers").rglob("*.py")):
        tree = ast.parse(p.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            body = [n for n in ast.walk(fn) if n is not fn]
            nested = {id(m) for n in body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                      for m in ast.walk(n)}
            for n in body:
                if id(n) in nested:
                    continue
                if isinstance(n, ast.Subscript) and isinstance(n.value, ast.Attribute) and n.value.attr == "present":
                    readers.append(f"{p.name}:{fn.name}")
                    break
                if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "zip" and any(
                        isinstance(a, ast.Name) and a.id == "present" for a in n.args):
                    readers.append(f"{p.name}:{fn.name}")
                    break
    assert readers == ["scene.py:layout"], readers

# ------------------------------------------------------------------------- signed distance / winding number
CONTACT_KERNEL = REPO / "trumans_vision" / "contact" / "kernels.py"
# fingerprints of the arithmetic: the solid angle as atan2 of a triple product (van Oosterom-Strackee), the
# barycentric inside-the-triangle test and the edge clamps of a point-triangle distance, the dipole term
_ARITHMETIC = {
    "solid angle": re.compile(r"\b(?:arctan2|atan2)\(\s*det\b"),
    "point-triangle inside test": re.compile(r"\bs\s*\+\s*u\s*<=\s*1\b"),
    "point-triangle edge clamp": re.compile(r"\bt[0-2]\s*=.*(?:clip|clamp)\("),
    "winding far field": re.compile(r"/\s*\(\s*fr2\s*\*"),
}
_NAMES = re.compile(r"(?:solid_angle|winding|tri_dist|tri_solid|point_triangle)", re.I)


def test_signed_distance_and_winding_arithmetic_lives_in_one_module():
    """The arithmetic is in ``contact/kernels.py`` only (numpy and torch run that one copy); a function of
    the package named for it elsewhere only delegates to ``kernels``; the brute-force reference is a test
    fixture, not a package module."""
    import ast

    bad = [f"{p.relative_to(REPO)}: {what}" for p, s in _sources() if p != CONTACT_KERNEL
           for what, pat in _ARITHMETIC.items() if pat.search(s)]
    assert not bad, f"a second copy of the contact arithmetic (keep it in contact/kernels.py): {bad}"
    assert all(pat.search(CONTACT_KERNEL.read_text()) for pat in _ARITHMETIC.values())  # the fingerprints bite
    for p, s in _sources():
        if p == CONTACT_KERNEL:
            continue
        for node in ast.walk(ast.parse(s)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _NAMES.search(node.name):
                calls = [n for n in ast.walk(node) if isinstance(n, ast.Attribute)
                         and isinstance(n.value, ast.Name) and n.value.id == "kernels"]
                assert calls, f"{p.relative_to(REPO)}:{node.lineno} {node.name}() must delegate to contact.kernels"
    assert not (REPO / "trumans_vision" / "contact" / "winding.py").exists()


def test_no_module_imports_private_contact_names():
    """No module reaches into a ``trumans_vision.contact`` module's private names (``from .sdf import
    _BRUTE_PAIRS`` was how the torch copy shared the numpy copy's constants): shared values are public."""
    import ast

    bad = []
    for p, s in _sources():
        in_contact = p.parent == REPO / "trumans_vision" / "contact"
        for node in ast.walk(ast.parse(s)):
            if not isinstance(node, ast.ImportFrom):
                continue
            mod = node.module or ""
            target_contact = mod.startswith("trumans_vision.contact") or (in_contact and node.level == 1)
            private = [a.name for a in node.names if a.name.startswith("_")]
            if target_contact and private:
                bad.append(f"{p.relative_to(REPO)}:{node.lineno} from {'.' * node.level}{mod} import {private}")
    assert not bad, bad
