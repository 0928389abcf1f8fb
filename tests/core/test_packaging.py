"""The wheel installs ONE import package with loaders/, renderers/ and train/ mapped into it (setup.cfg
package_dir), recipes included, importable from any working directory."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_wheel_maps_the_sibling_folders_into_trumans_vision(tmp_path):
    # build from a copy: pip builds in-tree, and a build/ folder left in the checkout would go stale
    src = tmp_path / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(".git", ".venv", "build", "dist", "*.egg-info",
                                                             "__pycache__", ".*_cache", "demo_out", "bench_out"))
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                        "-w", str(tmp_path / "dist"), str(src)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = (tmp_path / "dist").glob("trumans_vision-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    tops = {n.split("/")[0] for n in names if not n.startswith("trumans_vision-")}
    assert tops == {"trumans_vision"}  # no top-level loaders/renderers/train packages
    for mod in ("loaders/pw3d.py", "loaders/trumans_frames.py", "renderers/raster.py", "train/mixing.py",
                "train/recipes/mesh_3dpw_trumans_2to1.yaml", "body/model.py", "cli/__init__.py", "check/run.py"):
        assert f"trumans_vision/{mod}" in names, mod
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    code = ("import trumans_vision.loaders.pw3d as p, trumans_vision.train.recipe, trumans_vision.renderers.raster;"
            "print(p.__file__)")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().startswith(str(site))  # imported from the wheel, not the checkout
