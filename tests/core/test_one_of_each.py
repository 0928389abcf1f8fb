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
