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
