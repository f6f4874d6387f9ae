"""Headless Chromium for the page tests: Debian's `chromium` (installed by .ci/run).

Tests skip only when no Chromium is installed and CI is not set; in CI a missing browser fails.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def chromium() -> str:
    """The browser's path, or skip (outside CI) / fail (in CI)."""
    for name in NAMES:
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI"):
        pytest.fail("headless Chromium is required in CI (apt-get install chromium; .ci/run does it)")
    pytest.skip("chromium is not installed (apt-get install chromium)")


def _run(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    with tempfile.TemporaryDirectory() as profile:  # a fresh profile: no state between tests
        base = [
            chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            "--disable-extensions",
            "--disable-background-networking",
            f"--user-data-dir={profile}",
        ]
        return subprocess.run(base + args, capture_output=True, text=True, timeout=timeout)


def dump_dom(url: str, wait_ms: int = 0) -> str:
    """The page's DOM after loading (and `wait_ms` of virtual time for scripts)."""
    extra = [f"--virtual-time-budget={wait_ms}"] if wait_ms else []
    done = _run(extra + ["--dump-dom", url])
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def screenshot(url: str, out: Path, size: tuple[int, int] = (1200, 1800), wait_ms: int = 0) -> np.ndarray:
    """Screenshot the page to `out` (PNG); returns the image (H x W x 3|4 floats)."""
    import matplotlib.image

    extra = [f"--virtual-time-budget={wait_ms}"] if wait_ms else []
    done = _run(extra + [f"--window-size={size[0]},{size[1]}", f"--screenshot={out}", url])
    assert done.returncode == 0 and out.exists(), done.stderr[-2000:]
    return matplotlib.image.imread(out)


def not_blank(image: np.ndarray) -> bool:
    """More than one colour over a good part of the picture (not a white or error page)."""
    rgb = image[..., :3]
    ink = (np.abs(rgb - rgb[0, 0]).max(axis=-1) > 0.1).mean()
    return bool(ink > 0.02 and rgb.std() > 0.03)
