"""Every `trumans-vision ...` command the docs show is a valid command: the README's bash blocks, each CLI
command's --help examples and the recipes' header lines parse with the real parser, and a `train`
example's recipe and --set overrides load (names, schema, ratios against the batch size)."""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from trumans_vision.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[2]


def _commands(text: str) -> list[str]:
    """Command lines (backslash continuations joined) that run trumans-vision."""
    lines, out = text.replace("\\\\\n", "\\\n").splitlines(), []
    i = 0
    while i < len(lines):
        ln = lines[i].strip().lstrip("#").strip()
        while ln.endswith("\\") and i + 1 < len(lines):
            i += 1
            ln = ln[:-1] + " " + lines[i].strip().lstrip("#").strip()
        if re.match(r"^(trumans-vision |torchrun .*-m trumans_vision |sbatch .*--wrap )", ln):
            out.append(ln)
        i += 1
    return out


def _argv(line: str) -> list[str]:
    tokens = shlex.split(line, comments=True)
    for j, tok in enumerate(tokens):
        if tok.startswith("trumans-vision "):  # sbatch --wrap "trumans-vision ..."
            return shlex.split(tok)[1:]
        if tok == "trumans-vision":
            return tokens[j + 1:]
        if tok == "trumans_vision" and tokens[j - 1] == "-m":
            return tokens[j + 1:]
    raise AssertionError(line)


def _examples() -> list[tuple[str, str]]:
    found = []
    readme = (ROOT / "README.md").read_text()
    for block in re.findall(r"```bash\n(.*?)```", readme, flags=re.S):
        found += [("README.md", c) for c in _commands(block)]
    for name in COMMANDS:
        mod = importlib.import_module(f"trumans_vision.cli.{name.replace('-', '_')}")
        found += [(f"trumans-vision {name} --help", c) for c in _commands(mod.__doc__ or "")]
    for p in sorted((ROOT / "train" / "recipes").glob("*.yaml")):
        found += [(f"train/recipes/{p.name}", c) for c in _commands(p.read_text())]
    return found


EXAMPLES = _examples()


def test_the_docs_show_examples_of_every_command_group():
    where = {w for w, _ in EXAMPLES}
    assert "README.md" in where and "trumans-vision pack --help" in where and len(EXAMPLES) > 30


@pytest.mark.parametrize("where, line", EXAMPLES, ids=[f"{w}: {c[:60]}" for w, c in EXAMPLES])
def test_every_documented_command_parses(where, line):
    parser = build_parser()
    argv = _argv(line)
    try:
        args = parser.parse_args(argv)
    except SystemExit:
        pytest.fail(f"{where}: not a valid command: {line}")
    if args.command == "train":
        from trumans_vision.cli.train import recipe_overrides
        from trumans_vision.train.recipe import load_recipe

        load_recipe(args.recipe, recipe_overrides(args))  # a shipped recipe; every --set key and value valid
