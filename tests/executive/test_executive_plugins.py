"""A user's skill from a package outside the project's tree is a first-class mission step:
validated with file:line errors, in the schema, drawn in the tree, run, and judged.

The documented example package (docs/examples/geff_face_target) is copied to a temporary
folder, so nothing of the project's own tree makes it importable; the `geff` CLI runs in a
subprocess with that folder on PYTHONPATH, finding the skill either through the mission's
`plugins:` or through the package's `geff.skills` entry point (its dist-info next to it, as
`pip install` would leave it).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "docs" / "examples" / "geff_face_target"


def _geff(args: list[str], pythonpath: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    path = os.pathsep.join(p for p in (str(pythonpath), os.environ.get("PYTHONPATH", "")) if p)
    env = {**os.environ, "PYTHONPATH": path, "HF_HUB_OFFLINE": "1"}
    return subprocess.run(
        [sys.executable, "-m", "executive.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        cwd=pythonpath,
    )


@pytest.fixture()
def outside(tmp_path: Path) -> Path:
    """The example package, alone in a folder outside the project (no entry point yet)."""
    shutil.copytree(EXAMPLE / "geff_face_target", tmp_path / "geff_face_target")
    shutil.copy(EXAMPLE / "face_the_counter.yaml", tmp_path / "face_the_counter.yaml")
    return tmp_path


def _install_entry_point(folder: Path) -> None:
    info = folder / "geff_face_target-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: geff-face-target\nVersion: 0.1.0\n")
    (info / "entry_points.txt").write_text("[geff.skills]\nface_target = geff_face_target\n")


def test_a_mission_naming_the_plugin_validates_and_a_bad_key_is_reported_by_line(outside: Path) -> None:
    ok = _geff(["validate", "face_the_counter.yaml"], outside)
    assert ok.returncode == 0, ok.stderr
    bad = outside / "bad.yaml"
    bad.write_text(
        "name: bad\nworld: kitchen\nplugins: [geff_face_target]\nsteps:\n  - face_target: {txet: kitchen counter}\n"
    )
    out = _geff(["validate", "bad.yaml"], outside)
    assert out.returncode != 0
    assert "bad.yaml:5: steps[0].face_target.txet: unknown key" in out.stderr
    assert "did you mean 'text'" in out.stderr


def test_without_the_plugin_the_step_is_unknown_and_a_missing_plugin_says_which(outside: Path) -> None:
    text = (outside / "face_the_counter.yaml").read_text()
    (outside / "no_plugin.yaml").write_text(text.replace("plugins: [geff_face_target]\n", ""))
    out = _geff(["validate", "no_plugin.yaml"], outside)
    assert out.returncode != 0 and "unknown step 'face_target'" in out.stderr
    (outside / "typo.yaml").write_text(text.replace("[geff_face_target]", "[geff_face_targte]"))
    out = _geff(["validate", "typo.yaml"], outside)
    assert out.returncode != 0 and "typo.yaml:6: plugins: plugin 'geff_face_targte' failed to import" in out.stderr


def test_an_installed_entry_point_makes_the_step_known_to_schema_validate_and_tree(outside: Path) -> None:
    _install_entry_point(outside)
    schema = _geff(["schema"], outside)
    assert schema.returncode == 0, schema.stderr
    assert "FaceTargetStep" in json.loads(schema.stdout)["$defs"]
    text = (outside / "face_the_counter.yaml").read_text().replace("plugins: [geff_face_target]\n", "")
    (outside / "installed.yaml").write_text(text)
    assert _geff(["validate", "installed.yaml"], outside).returncode == 0
    tree = _geff(["tree", "installed.yaml"], outside)
    assert tree.returncode == 0, tree.stderr
    assert "1 face_target" in tree.stdout and "FaceTarget" in tree.stdout


def test_the_schema_lists_a_plugin_named_on_the_command_line(outside: Path) -> None:
    schema = _geff(["schema", "--plugins", "geff_face_target"], outside)
    assert schema.returncode == 0, schema.stderr
    defs = json.loads(schema.stdout)["$defs"]
    assert "text" in defs["FaceTargetParams"]["properties"]


@pytest.mark.timeout(900)
def test_the_plugin_step_runs_in_simulation_and_the_judge_checks_it(outside: Path) -> None:
    out = _geff(["run", "face_the_counter.yaml", "--report", "report", "--quiet"], outside)
    assert out.returncode == 0, out.stdout + out.stderr
    report = json.loads((outside / "report" / "report.json").read_text())
    truth = report["ground_truth"]
    assert truth["checks"] == {"facing": True} and truth["task_success"] and truth["belief_agrees"]
    assert [e["event"] for e in map(json.loads, (outside / "report" / "run.jsonl").read_text().splitlines())].count(
        "run_end"
    ) == 1
