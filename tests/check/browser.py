"""Headless Chromium for report tests: screenshot and DOM of a local HTML file (no network)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--allow-file-access-from-files"]


def chromium() -> str | None:
    """Path of a Chromium binary, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        p = shutil.which(name)
        if p:
            return p
    return None


def _run(args: list[str], profile: Path, timeout: float = 60.0) -> subprocess.CompletedProcess:
    exe = chromium()
    assert exe is not None
    return subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True, text=True,
                          timeout=timeout, check=False)


def screenshot(html: Path, png: Path, profile: Path, size=(1200, 900)) -> subprocess.CompletedProcess:
    return _run([f"--screenshot={png}", f"--window-size={size[0]},{size[1]}", html.resolve().as_uri()], profile)


def dump_dom(html: Path, profile: Path) -> str:
    return _run(["--dump-dom", html.resolve().as_uri()], profile).stdout
