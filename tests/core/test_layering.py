"""The dependency rule (ARCHITECTURE.md "Layout"), checked on every module of the package, statically (``ast``,
so imports inside functions count too) and by importing each module once.

core (``trumans_vision/`` minus cli, check, synthetic, calibrate) imports none of loaders / renderers / train nor the
application layers; renderers and loaders import only the core (never each other); train imports core and
loaders. cli, check, synthetic and calibrate sit on top and may import anything.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
FOLDERS = {"trumans_vision": REPO / "trumans_vision", "trumans_vision.loaders": REPO / "loaders",
           "trumans_vision.renderers": REPO / "renderers", "trumans_vision.train": REPO / "train"}
APP = ("cli", "check", "synthetic", "calibrate")
PARTS = ("loaders", "renderers", "train") + APP
FORBIDDEN = {
    "core": set(PARTS),
    "renderers": {"loaders", "train", *APP},
    "loaders": {"renderers", "train", *APP},
    "train": {"renderers", *APP},
}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for prefix, folder in FOLDERS.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            if prefix == "trumans_vision" and parts and parts[0] in ("loaders", "renderers", "train"):
                continue  # not a real place (the sibling folders are mapped in by setup.cfg)
            out.append((".".join([prefix, *parts]), path))
    return out


MODULES = _modules()


def _layer(module: str) -> str:
    if module == "trumans_vision.__main__":  # ``python -m trumans_vision`` is the CLI
        return "cli"
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in PARTS else "core"


def _imports(module: str, path: Path) -> set[str]:
    """Absolute names of every ``trumans_vision`` module imported anywhere in the file."""
    is_pkg = path.name == "__init__.py"
    package = module if is_pkg else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names.add(mod)
            names |= {f"{mod}.{a.name}" for a in node.names}
    return {n for n in names if n == "trumans_vision" or n.startswith("trumans_vision.")}


def test_every_module_is_seen():
    names = {m for m, _ in MODULES}
    for m in ("trumans_vision.cameras", "trumans_vision.release.reader", "trumans_vision.io.video",
              "trumans_vision.renderers.job", "trumans_vision.loaders.trumans_frames", "trumans_vision.train.data",
              "trumans_vision.synthetic.release", "trumans_vision.check.run"):
        assert m in names
    assert len(names) > 80


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_dependency_rule(module, path):
    layer = _layer(module)
    if layer in APP:
        return
    bad = sorted(n for n in _imports(module, path) if _layer(n) in FORBIDDEN[layer])
    assert not bad, f"{path.relative_to(REPO)} ({layer}) imports {', '.join(bad)}"


def test_the_rule_catches_a_lazy_import(tmp_path):
    """The checker itself: an import inside a function of a renderers module is found."""
    p = tmp_path / "x.py"
    p.write_text("def f():\n    from trumans_vision.loaders.trumans_frames import TrumansFrames\n"
                 "    from ..loaders import pw3d\n")
    got = _imports("trumans_vision.renderers.x", p)
    assert {_layer(n) for n in got} == {"loaders"} and "trumans_vision.loaders.pw3d" in got


@pytest.mark.parametrize("module", [m for m, _ in MODULES if not m.endswith("__main__")])  # __main__ runs the CLI
def test_every_module_imports(module):
    importlib.import_module(module)
