"""A new user's training run on mannequins, as a separate process: every warning is one line without a
source line, the mannequin notice appears once for the whole process tree (main + DataLoader workers),
and the default number of workers fits the machine (no torch "suggested max number of worker" warning)."""

import json
import os
import subprocess
import sys

import yaml

from tests.train.test_cli import contact_recipe


def test_train_on_mannequins_prints_one_line_once_and_fits_the_cpus(tmp_path):
    p = contact_recipe(tmp_path)
    r = yaml.safe_load(p.read_text())
    for d in r["datasets"].values():
        d["loader"] = "tests.train.synthetic:PosingSamples"
    del r["train"]["num_workers"]  # the default: min(8, CPUs)
    p.write_text(yaml.safe_dump(r))
    env = {k: v for k, v in os.environ.items()
           if k not in ("TRUMANS_VISION_BODY_MODELS", "TRUMANS_VISION_MANNEQUIN_NOTICE_SHOWN", "PYTHONWARNINGS")}
    env["PYTHONPATH"] = os.pathsep.join([os.getcwd(), env.get("PYTHONPATH", "")])
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "trumans_vision", "train", str(p), "--out", str(out),
                           "--root", f"damon={tmp_path}", "--root", f"trumans={tmp_path}", "--set", "train.steps=2",
                           "--no-progress"], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert [ln for ln in lines if "MannequinWarning" in ln] == lines and len(lines) == 1, proc.stderr
    assert lines[0].startswith("MannequinWarning: trumans_vision: no licensed SMPL-X/SMPL files configured")
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert log[0]["num_workers"] == min(8, len(os.sched_getaffinity(0))) > 0


def test_default_num_workers_is_min_8_cpus(monkeypatch):
    from trumans_vision.train.loop import resolve_num_workers
    from trumans_vision.train.recipe import list_recipes, load_recipe

    assert all(load_recipe(n)["train"]["num_workers"] is None for n in list_recipes())  # no recipe pins 8
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(3)))
    assert resolve_num_workers(None) == 3 and resolve_num_workers("auto") == 3 and resolve_num_workers(5) == 5
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)))
    assert resolve_num_workers(None) == 8
