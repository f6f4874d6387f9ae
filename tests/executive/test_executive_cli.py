"""The mission commands of `geff`: validate, schema, task --dry-run (no motion), tree."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from executive.cli import main

GOOD = """\
name: fetch-apple
world: kitchen
steps:
  - explore: {until: table}
  - navigate_to: {target: table}
  - search_object: {object: apple, within: table}
  - grasp:
"""


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_validate_prints_ok_for_good_files_and_exits_zero(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["validate", write(tmp_path, "good.yaml", GOOD)]) == 0
    assert "ok (fetch-apple: explore -> navigate_to -> search_object -> grasp)" in capsys.readouterr().out


def test_validate_reports_every_error_of_every_file_as_file_line_field_message(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    bad = write(
        tmp_path, "bad.yaml", GOOD.replace("target: table", "targte: table").replace("grasp:", "grasp: {method: x}")
    )
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\x00\x01\x02")
    good = write(tmp_path, "good.yaml", GOOD)
    assert main(["validate", bad, str(binary), good]) == 2  # invalid input
    captured = capsys.readouterr()
    errors = captured.err.strip().splitlines()
    assert any(e.startswith(f"{bad}:5: steps[1].navigate_to.targte: unknown key") for e in errors)
    assert any(e.startswith(f"{bad}:5: steps[1].navigate_to.target: required key is missing") for e in errors)
    assert any(e.startswith(f"{bad}:7: steps[3].grasp.method: ") for e in errors)
    assert any(e.startswith(f"{binary}:1: ") and "binary" in e for e in errors)
    assert "Traceback" not in captured.err
    assert f"{good}: ok" in captured.out


def test_schema_is_json_schema_for_mission_files(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["title"] == "geff mission"
    assert {"name", "world", "perception", "task", "steps"} <= set(schema["properties"])


def test_task_dry_run_prints_the_mission_yaml_it_would_run(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["task", "grasp the mug by its handle on the kitchen counter", "--dry-run"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert data["world"] == "kitchen"
    assert [next(iter(s)) for s in data["steps"]] == [
        "explore",
        "navigate_to",
        "search_object",
        "wrist_multiview",
        "part_query",
        "grasp",
    ]
    assert data["steps"][4]["part_query"]["part"] == "handle"


def test_task_it_cannot_understand_exits_one_with_the_reason_and_no_run(capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import executive.cli.mission as cli_mission

    def no_motion(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("a run was started for text that did not parse")

    monkeypatch.setattr(cli_mission, "_execute", no_motion)
    assert main(["task", "make me a sandwich"]) == 2  # invalid input
    err = capsys.readouterr().err
    assert err.startswith("geff task: cannot understand the task: 'make' at the start is not a verb")
    assert "Traceback" not in err


def test_run_refuses_an_invalid_mission_before_anything_moves(tmp_path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import executive.cli.mission as cli_mission

    monkeypatch.setattr(cli_mission, "_execute", lambda *a, **k: pytest.fail("ran an invalid mission"))
    bad = write(tmp_path, "bad.yaml", "name: x\nsteps:\n  - part_query: {part: handle}\n")
    assert main(["run", bad]) == 2  # invalid input
    assert "part_query needs an object located" in capsys.readouterr().err


@pytest.mark.parametrize("fmt", ["ascii", "dot"])
def test_tree_prints_the_mission_tree_with_every_step(tmp_path, capsys, fmt) -> None:  # type: ignore[no-untyped-def]
    assert main(["tree", write(tmp_path, "m.yaml", GOOD), "--format", fmt]) == 0
    out = capsys.readouterr().out
    for label in ("1 explore", "2 navigate_to", "3 search_object", "4 grasp", "SafetyGuard"):
        assert label in out
    if fmt == "dot":
        assert out.lstrip().startswith(("digraph", "strict digraph"))


def test_tree_svg_writes_a_picture_and_its_dot(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "tree.svg"
    assert main(["tree", write(tmp_path, "m.yaml", GOOD), "--format", "svg", "--out", str(out)]) == 0
    assert out.read_text().lstrip().startswith(("<?xml", "<svg"))
    assert (tmp_path / "tree.dot").exists()
    assert "wrote" in capsys.readouterr().err
