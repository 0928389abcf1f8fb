"""RenderSettings (renderers/settings.py): every job setting checked once, with the one-line messages the job
and the CLI gave before the settings object existed; ``render_release`` takes the settings or their fields as
keywords (the same files); the manifest header is written from the settings; the CLI builds one."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from trumans_vision._checks import UsageError

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

# (field values, the exact message): the messages render_release raised before RenderSettings (start of
# issue 21 item 6), except ``writers`` (the old message named the pool's ``workers``) and the three that used
# to be tracebacks (shard (2, 2): IndexError; device "tpu": torch's RuntimeError; a malformed shard tuple).
BAD = [
    ({"modalities": ("rgb", "colour")}, "modalities: expected one of rgb, depth, seg, normal; got 'colour'"),
    ({"modalities": "rgb,x"}, "modalities: expected one of rgb, depth, seg, normal; got 'x'"),
    ({"modalities": (), "contact": False}, "modalities: nothing to render (no modality and no contact)"),
    ({"modalities": "", "contact": False}, "modalities: nothing to render (no modality and no contact)"),
    ({"every": 0}, "every: expected a positive frame step, got 0"),
    ({"every": -3}, "every: expected a positive frame step, got -3"),
    ({"clamp": 0.0}, "clamp: expected a positive distance in metres, got 0.0"),
    ({"clamp": -1}, "clamp: expected a positive distance in metres, got -1"),
    ({"clamp": float("nan")}, "clamp: expected a positive distance in metres, got nan"),
    ({"threshold": 0.5}, "threshold: expected a value inside (-0.1, 0.1) m (the stored clamp), got 0.5"),
    ({"threshold": -0.1}, "threshold: expected a value inside (-0.1, 0.1) m (the stored clamp), got -0.1"),
    ({"threshold": 0.3, "clamp": 0.2}, "threshold: expected a value inside (-0.2, 0.2) m (the stored clamp), got 0.3"),
    ({"scale": 0}, "scale: expected a factor in (0, 4], got 0"),
    ({"scale": 5.0}, "scale: expected a factor in (0, 4], got 5.0"),
    ({"views": "follow,top"}, "views: unknown view 'top'; expected follow, ego, orbit:N, file:PATH"),
    ({"views": "orbit:x"}, "views: orbit needs a camera count, e.g. orbit:4; got 'orbit:x'"),
    ({"views": ","}, "views: no view given; expected a comma list of follow, ego, orbit:N, file:PATH"),
    ({"views": "ego,ego"}, "views: a view is named twice in 'ego,ego'"),
    ({"rotation": "rows"}, "rotation: expected one of official, column; got 'rows'"),
    ({"shard": "3/2"}, "shard: expected 0 <= i < N, got '3/2'"),
    ({"shard": "a"}, "shard: expected i/N (e.g. 0/2), got 'a'"),
    ({"shard": (2, 2)}, "shard: expected 0 <= i < N, got (2, 2)"),
    ({"shard": (1,)}, "shard: expected (i, N) or 'i/N' (e.g. 0/2), got (1,)"),
    ({"device": "tpu"}, "device: expected a torch device such as cpu, cuda or cuda:1, got 'tpu'"),
    ({"writers": -1}, "writers: expected a count >= 0, got -1"),
    ({"body_chunk": 0}, "body_chunk: expected a positive frame count, got 0"),
]


@pytest.mark.parametrize("values,message", BAD, ids=[m.split(":")[0] + f"-{i}" for i, (_, m) in enumerate(BAD)])
def test_every_bad_field_is_one_exact_line(values, message):
    from trumans_vision.renderers import RenderSettings

    with pytest.raises(UsageError) as e:
        RenderSettings(**values)
    assert str(e.value) == message


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message when CUDA is absent")
def test_cuda_without_cuda_is_the_old_message():
    from trumans_vision.renderers import RenderSettings

    with pytest.raises(UsageError) as e:
        RenderSettings(device="cuda:1")
    assert str(e.value) == "device: cuda:1 asked but torch sees no CUDA device"


def test_wrong_types_are_type_errors():
    from trumans_vision.renderers import RenderSettings

    for values in ({"every": "2"}, {"threshold": "0.02"}, {"scale": None}, {"writers": 1.5j},
                   {"appearance": "room"}):
        with pytest.raises(TypeError, match=next(iter(values))):
            RenderSettings(**values)


def test_values_are_normalised_once_and_frozen():
    from trumans_vision.renderers import RenderSettings

    s = RenderSettings(views="ego, orbit:2", modalities="depth,rgb,depth", threshold=0, clamp=1, every=3.0,
                       segments="A", shard="1/4", device="cpu", flat_hand_mean=0)
    assert s.modalities == ("depth", "rgb")                      # comma string, duplicates dropped, order kept
    assert s.view_names == ["ego", "orbit_0", "orbit_1"] and s.views == "ego, orbit:2"
    assert (s.threshold, s.clamp, s.every) == (0.0, 1.0, 3)
    assert type(s.threshold) is float and type(s.clamp) is float and type(s.every) is int
    assert s.segments == ("A",) and s.shard == (1, 4) and s.device == torch.device("cpu")
    assert s.flat_hand_mean is False and s.contact is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.every = 0
    t = dataclasses.replace(s, every=2)                          # a change is checked again
    assert t.every == 2 and t.modalities == s.modalities and t.view_names == s.view_names
    with pytest.raises(UsageError, match="every: expected a positive frame step, got 0"):
        dataclasses.replace(s, every=0)
    assert RenderSettings() == RenderSettings(modalities="rgb,depth,seg")
    assert RenderSettings(**{f.name: getattr(s, f.name) for f in dataclasses.fields(s)}) == s  # fields = settings


def test_select_checks_segment_names_against_the_release(trumans_synth):
    from trumans_vision.release import TrumansRelease
    from trumans_vision.renderers import RenderSettings

    segs = TrumansRelease(trumans_synth.root).segments
    names = [g.name for g in segs]
    assert [g.name for g in RenderSettings().select(segs)] == names
    got = RenderSettings(segments=[names[2], names[0]]).select(segs)
    assert [g.name for g in got] == [names[0], names[2]]             # release order, not the asked order
    with pytest.raises(UsageError) as e:
        RenderSettings(segments=["nope"]).select(segs)
    assert str(e.value) == (f"segments: unknown segment 'nope'; the release has 3 (e.g. {', '.join(names)})")


def test_shard_from_the_environment_is_read_when_the_job_runs(monkeypatch):
    from trumans_vision.renderers import RenderSettings

    s = RenderSettings()
    monkeypatch.setenv("RANK", "2")
    monkeypatch.setenv("WORLD_SIZE", "3")
    assert s.shard is None and s.resolved_shard() == (2, 3)
    assert RenderSettings(shard=(0, 5)).resolved_shard() == (0, 5)


def test_cli_builds_the_settings():
    """``trumans-vision render`` arguments -> the RenderSettings a library caller would write."""
    import argparse

    from trumans_vision.cli.render import add_arguments, settings_from_args
    from trumans_vision.renderers import RenderSettings
    from trumans_vision.renderers.appearance import AppearanceOptions

    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["rel", "out", "--views", "follow,orbit:2", "--modalities", "rgb,normal", "--no-contact",
                         "--threshold", "0.03", "--clamp", "0.2", "--every", "5", "--segments", "a", "b",
                         "--shard", "1/3", "--device", "cpu", "--writers", "0", "--rotation", "column",
                         "--scale", "0.5", "--model-path", "/m", "--flat-hand-mean", "false",
                         "--body-look", "palette", "--lighting", "room", "--appearance-seed", "7", "--quiet"])
    want = RenderSettings(views="follow,orbit:2", modalities=("rgb", "normal"), contact=False, threshold=0.03,
                          clamp=0.2, every=5, segments=["a", "b"], shard=(1, 3), device="cpu", writers=0,
                          rotation="column", scale=0.5, model_path="/m", flat_hand_mean=False,
                          appearance=AppearanceOptions(None, body="palette", lighting="room", seed=7),
                          progress=False)
    assert settings_from_args(args) == want
    assert settings_from_args(p.parse_args(["rel", "out"])) == RenderSettings(appearance=AppearanceOptions())


@pytest.mark.parametrize("extra,message", [
    (["--every", "0"], "every: expected a positive frame step, got 0"),
    (["--modalities", "rgb,x"], "modalities: expected one of rgb, depth, seg, normal; got 'x'"),
    (["--writers", "-2"], "writers: expected a count >= 0, got -2"),
    (["--shard", "3/2"], "shard: expected 0 <= i < N, got '3/2'"),
    (["--device", "tpu"], "device: expected a torch device such as cpu, cuda or cuda:1, got 'tpu'"),
])
def test_cli_setting_errors_stop_before_the_release_is_read(extra, message, tmp_path, capsys):
    """The settings are checked first: the release folder does not even exist, the error names the setting."""
    from trumans_vision.cli import main

    code = main(["render", str(tmp_path / "no-release"), str(tmp_path / "out"), "--quiet", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err == f"trumans-vision render: error: {message}", err
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------------------------------- the job
RUN = {"views": "ego,orbit:1", "modalities": ("depth", "seg"), "every": 39, "scale": 0.25, "progress": False,
       "threshold": 0.03, "clamp": 0.2}


@pytest.fixture(scope="module")
def body():
    from trumans_vision.body import BodyModel

    torch.set_num_threads(1)
    return BodyModel("smplx", gender="male")


def _tree(root: Path) -> dict[str, str]:
    """sha256 of every file's bytes (EXR: decoded pixels; OpenImageIO stamps a DateTime into the header)."""
    from trumans_vision.io import read_exr

    return {str(p.relative_to(root)): hashlib.sha256(read_exr(p).tobytes() if p.suffix == ".exr"
                                                     else p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".manifest.lock"}


def test_settings_and_keywords_render_the_same_bytes_and_header(trumans_synth, tmp_path, body):
    from trumans_vision.renderers import RenderSettings, render_release

    seg = trumans_synth.segments[1]["name"]
    by_kw, by_settings = tmp_path / "kw", tmp_path / "settings"
    a = render_release(trumans_synth.root, by_kw, segments=[seg], body_model=body, **RUN)
    s = RenderSettings(segments=seg, body_model=body, **{**RUN, "modalities": "depth,seg"})
    b = render_release(trumans_synth.root, by_settings, settings=s)
    assert a.rendered == b.rendered == [seg] and a.frames == b.frames == 2       # 40 frames, every 39: 0 and 39
    got = _tree(by_settings)
    assert got == _tree(by_kw) and len(got) > 10
    man = json.loads((by_settings / "manifest.json").read_text())
    assert {k: man[k] for k in ("views", "view_spec", "modalities", "contact", "contact_threshold",
                                "contact_clamp", "every", "scale", "rotation", "flat_hand_mean")} == {
        "views": ["ego", "orbit_0"], "view_spec": "ego,orbit:1", "modalities": ["depth", "seg"], "contact": True,
        "contact_threshold": 0.03, "contact_clamp": 0.2, "every": 39, "scale": 0.25, "rotation": "official",
        "flat_hand_mean": True}
    assert "appearance" not in man and man["segments"][seg]["frame_ids"] == [0, 39]
    signed = np.load(by_settings / seg / "arrays" / "contact.signed.npy").astype(np.float32)
    assert signed.shape == (2, body.num_vertices) and np.abs(signed).max() <= 0.2 + 1e-3  # the asked clamp

    # keywords next to settings replace its fields; a changed setting is refused by the resume check
    c = render_release(trumans_synth.root, by_settings, settings=dataclasses.replace(s, segments=None),
                       segments=[seg])
    assert c.skipped == [seg] and c.frames == 0 and _tree(by_settings) == got
    with pytest.raises(UsageError) as e:
        render_release(trumans_synth.root, by_settings, settings=s, clamp=0.1)
    assert str(e.value) == (f"{by_settings / 'manifest.json'}: output holds a rendered dataset with other settings "
                            "(contact_clamp: 0.2 there, 0.1 asked); choose another OUT")
    with pytest.raises(TypeError, match="settings: expected RenderSettings"):
        render_release(trumans_synth.root, by_settings, settings=dict(RUN))


def test_the_job_passes_one_context_not_positional_arguments():
    """``_render_segment`` takes the run context, the segment and its frames (it took 21 positional
    arguments); a new setting reaches it through ``run.settings``."""
    import inspect

    from trumans_vision.renderers import job

    assert list(inspect.signature(job._render_segment).parameters) == ["run", "seg", "frames"]
    assert "settings" in {f.name for f in dataclasses.fields(job.RunContext)}
