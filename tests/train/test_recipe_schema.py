"""Recipe settings are strict, through the real CLI: an unknown key names the nearest valid one, types and
ranges are checked, a batch the ratios do not divide is refused; each is one line, exit 2, nothing started."""

import pytest
import yaml

from tests.train.test_cli import contact_recipe
from trumans_vision.cli import main
from trumans_vision.train.recipe import load_recipe


def _train(tmp_path, *args):
    p = contact_recipe(tmp_path)
    return main(["train", str(p), "--out", str(tmp_path / "run"), "--root", f"damon={tmp_path}",
                 "--root", f"trumans={tmp_path}", "--no-progress", *args])


def _refused(tmp_path, capsys, *args) -> str:
    """``train`` with ``args`` exits 2 with one stderr line (returned) and starts nothing: no run folder, so
    no recipe.yaml with the typo, no log, no checkpoint."""
    assert _train(tmp_path, *args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert not (tmp_path / "run").exists()
    return err


@pytest.mark.parametrize("setting, line", [
    ("train.stepz=3", "--set train.stepz=3: unknown key 'train.stepz'; did you mean 'train.steps'?"),
    ("trian.steps=1", "--set trian.steps=1: unknown key 'trian.steps'; did you mean 'train.steps'?"),
    ("datasets.damn.root=/x", "unknown key 'datasets.damn.root'; did you mean 'datasets.damon.root'?"),
    ("datasets.damon.rot=/x", "unknown key 'datasets.damon.rot'; did you mean 'datasets.damon.root'?"),
    ("loss.contact_pos_wieght=2", "did you mean 'loss.contact_pos_weight'?"),
    ("train.schedule.decay=3", "unknown key 'train.schedule.decay'; valid train.schedule keys: name, warmup_steps"),
])
def test_unknown_key_is_one_line_naming_the_nearest_and_nothing_starts(tmp_path, capsys, setting, line):
    err = _refused(tmp_path, capsys, "--set", setting)
    assert line in err, err


@pytest.mark.parametrize("setting, line", [
    ("train.steps=0", "recipe train.steps: expected an integer > 0, got 0"),
    ("train.steps=2.5", "recipe train.steps: expected an integer > 0, got 2.5"),
    ("train.batch_size=-4", "recipe train.batch_size: expected an integer > 0, got -4"),
    ("train.lr=fast", "recipe train.lr: expected a number >= 0, got 'fast'"),
    ("train.amp=maybe", "recipe train.amp: expected true or false, got 'maybe'"),
    ("train.num_workers=-1", "recipe train.num_workers: expected an integer >= 0, got -1"),
    ("train.log_every=0", "recipe train.log_every: expected an integer > 0, got 0"),
    ("image_size=[64,0]", "recipe image_size: expected a size > 0 or [H, W], got [64, 0]"),
    ("loss.contact=-1", "recipe loss.contact: expected a number >= 0, got -1"),
    ("eval.geodesic=straight", "recipe eval.geodesic: expected one of auto, edges, exact, matrix; got 'straight'"),
    ("ratios=damon:1.5,trumans:1", "recipe ratios: weight of 'damon' must be a positive integer, got 1.5"),
    ("ratios=damon:0,trumans:1", "weight of 'damon' must be > 0"),
])
def test_types_and_ranges_are_one_line(tmp_path, capsys, setting, line):
    err = _refused(tmp_path, capsys, "--set", setting)
    assert line in err, err


def test_batch_size_not_a_multiple_of_the_ratios_sum_names_both(tmp_path, capsys):
    """`--set train.batch_size=4` on a 2:1 mix used to give 3 + 1 per batch; now it is refused."""
    err = _refused(tmp_path, capsys, "--set", "ratios=damon:2,trumans:1", "--set", "train.batch_size=4")
    assert ("recipe train.batch_size: 4 is not a multiple of 3, the sum of the ratios damon:2,trumans:1: "
            "no batch could hold those exact counts; use 3 or 6") in err
    assert not (tmp_path / "run").exists()
    # the shipped 2:1 recipes hold a batch size that the ratios divide
    for name in ("mesh_3dpw_trumans_2to1", "contact_rich_trumans_2to1", "contact_damon_trumans_2to1"):
        assert load_recipe(name)["train"]["batch_size"] % 3 == 0
    with pytest.raises(ValueError, match="4 is not a multiple of 3"):
        load_recipe("mesh_3dpw_trumans_2to1", ["train.batch_size=4"])


def test_a_multiple_of_the_sum_trains_with_the_exact_counts(tmp_path, capsys):
    from trumans_vision.train.loop import load_checkpoint

    assert _train(tmp_path, "--set", "ratios=damon:2,trumans:1", "--set", "train.batch_size=6",
                  "--set", "train.steps=2") == 0
    saved = yaml.safe_load((tmp_path / "run" / "recipe.yaml").read_text())
    assert saved["ratios"] == "damon:2,trumans:1" and saved["train"]["batch_size"] == 6
    assert load_checkpoint(tmp_path / "run" / "checkpoint.pt")["sampler"]["counts"] == {"damon": 4, "trumans": 2}


def test_loader_arguments_are_checked_against_the_loader(tmp_path, capsys):
    err = _refused(tmp_path, capsys, "--set", "datasets.damon.args.nn=3")
    assert "recipe datasets.damon.args.nn: SchemaSamples takes no argument 'nn'; did you mean 'n'?" in err


def test_recipe_file_keys_are_checked_too(tmp_path, capsys):
    p = contact_recipe(tmp_path)
    r = yaml.safe_load(p.read_text())
    r["train"]["stepz"] = 5
    p.write_text(yaml.safe_dump(r))
    assert main(["train", str(p), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "recipe: unknown key 'train.stepz'; did you mean 'train.steps'?" in capsys.readouterr().err


def test_yaml_spellings_are_normalised():
    r = load_recipe("mesh_3dpw", ["train.lr=1e-3", "image_size=128", "train.num_workers=auto"])
    assert r["train"]["lr"] == 1e-3 and r["image_size"] == [128, 128] and r["train"]["num_workers"] is None
    # a section replaced whole keeps the defaults of the keys it does not name
    r = load_recipe("mesh_3dpw", ["train.schedule={name: cosine}"])
    assert r["train"]["schedule"]["name"] == "cosine" and r["train"]["schedule"]["warmup_steps"] == 0
