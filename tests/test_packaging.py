"""The wheel ships the package data, and the demo's first phase runs from it in a fresh venv.

The fresh venv gets the dependencies (torch, mujoco, ...) from the running interpreter's
site-packages (added as site dirs after its own), and geff-mm from the wheel, installed into its own
site-packages; the test checks that `executive` is imported from there. It runs outside the checkout.
"""

from __future__ import annotations

import json
import os
import site
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = [
    "drivers/data/z1.urdf",
    "perception/geff/data/geff_small.pt",
    "perception/geff/data/heldout_views.npz",
    "perception/geff/data/geff_small_loss.png",
    "sim/worlds/kitchen.yaml",
]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    wheels = list(out.glob("geff_mm-*.whl"))
    assert len(wheels) == 1
    return wheels[0]


def test_the_wheel_holds_the_package_data(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for path in DATA:
        assert path in names, path
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    shipped_dirs = ("drivers/", "perception/", "sim/", "executive/", "skills/", "motion/")
    for path in tracked:  # every tracked file under a package is in the wheel
        if path.startswith(shipped_dirs) and not path.endswith((".md",)):
            assert path in names, f"{path} is not in the wheel (pyproject.toml package-data)"


def test_the_demos_first_phase_runs_from_the_wheel_in_a_fresh_venv(wheel: Path, tmp_path: Path) -> None:
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    deps = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"], *site.getsitepackages()]
    # Site dirs (their own .pth files, e.g. pinocchio's cmeel prefix, run), after the wheel's own dir;
    # the editable install's finder found there comes after the path finder, so the wheel wins.
    lines = [f"import site; site.addsitedir({d!r})" for d in dict.fromkeys(deps)]
    (Path(purelib) / "zz_deps.pth").write_text("\n".join(lines) + "\n")
    install = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", purelib, str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert install.returncode == 0, install.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    where = subprocess.run(
        [str(python), "-c", "import executive, sim.catalog; print(executive.__file__)"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert where.returncode == 0, where.stderr[-3000:]
    assert where.stdout.strip().startswith(purelib), where.stdout
    report = tmp_path / "demo"
    done = subprocess.run(
        [
            str(python),
            "-m",
            "executive.cli",
            "task",
            "grasp the mug by its handle on the kitchen counter",
            "--report",
            str(report),
            "--max-time",
            "3",
            "-q",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 1, done.stderr[-3000:]  # exit 1: three simulated seconds end the run
    data = json.loads((report / "report.json").read_text())
    assert data["outcome"] == "timeout" and data["phases"][0]["step"] == "explore"
    assert data["phases"][0]["status"] == "running" or data["phases"][0]["started_at"] is not None
    assert (report / "report.html").exists()
