"""The README's Python snippets run as written, each on its own (a fresh namespace), in a folder where
`trumans-vision demo` has written its outputs (demo_out/: the rendered frames, synthetic 3DPW, RICH,
DAMON). The demo runs for real here (its release step reuses the session's synthetic release)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


@pytest.fixture(scope="module")
def demo_folder(trumans_synth, tmp_path_factory):
    import torch

    from trumans_vision.cli import main

    folder = tmp_path_factory.mktemp("readme")
    (folder / "demo_out").mkdir()
    (folder / "demo_out" / "Data_release").symlink_to(trumans_synth.root, target_is_directory=True)
    n = torch.get_num_threads()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert main(["demo", "--out", str(folder / "demo_out"), "--views", "follow,ego", "--train-steps", "0",
                         "--no-check"]) == 0
    finally:
        torch.set_num_threads(n)
    for sub in ("rendered/manifest.json", "3DPW/sequenceFiles/train", "RICH/data/bodies/train", "DAMON"):
        assert (folder / "demo_out" / sub).exists(), sub
    return folder


def test_the_readme_has_the_snippets_it_should():
    text = "\n".join(BLOCKS)
    assert len(BLOCKS) >= 5 and "/data/" not in text  # nothing that needs data the demo does not write
    assert "read_exr" in text and "RatioBatchSampler" in text and "run_check" in text


@pytest.mark.parametrize("i", range(len(BLOCKS)), ids=[b.strip().splitlines()[-1][:50] for b in BLOCKS])
def test_each_python_snippet_runs_as_written_on_the_demos_outputs(demo_folder, monkeypatch, i, capsys):
    monkeypatch.chdir(demo_folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(BLOCKS[i], f"README.md python block {i + 1}", "exec"), {"__name__": "__readme__"})
    out = capsys.readouterr().out
    if "RatioBatchSampler" in BLOCKS[i]:
        assert out.split() == ["16", "8"]
    if "read_exr" in BLOCKS[i]:
        assert " True " in out
