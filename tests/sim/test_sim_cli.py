"""`geff sim ...` and `geff bench sim` through the real CLI entry point."""

from __future__ import annotations

import json

from executive.cli import main


def test_sim_worlds_lists_the_builtin_worlds(capsys):
    assert main(["sim", "worlds", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    names = [w["name"] for w in out["worlds"]]
    assert names == ["lab", "meeting_room", "kitchen", "office", "parking_lot"]
    assert out["default"] == "kitchen"
    kitchen = out["worlds"][names.index("kitchen")]
    assert kitchen["area_m2"] == 60 and "kitchen counter" in kitchen["receptacles"] and "mug" in kitchen["objects"]
    assert {"object": "mug", "on": "kitchen counter"} in kitchen["placements"]
    assert all(p["on"] in kitchen["receptacles"] or "pose" in p for p in kitchen["placements"])


def test_sim_worlds_says_which_receptacle_each_object_sits_on(capsys):
    assert main(["sim", "worlds"]) == 0
    lines = [line.strip() for line in capsys.readouterr().out.splitlines()]
    assert "mug on kitchen counter" in lines
    assert "apple on lab table (appears at 20 s)" in lines


def test_sim_show_writes_a_png(tmp_path, capsys):
    out = tmp_path / "top.png"
    assert main(["sim", "show", "parking_lot", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_render_writes_rgb_depth_and_segmentation(tmp_path):
    out = tmp_path / "f.png"
    assert (
        main(
            [
                "sim",
                "render",
                "kitchen",
                "--camera",
                "head",
                "--pose",
                "2.75,4.55,90",
                "--out",
                str(out),
                "--width",
                "64",
                "--height",
                "48",
            ]
        )
        == 0
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_render_a_wrist_view_with_the_arm_posed(tmp_path, capsys):
    out = tmp_path / "w.png"
    assert (
        main(
            [
                "sim",
                "render",
                "kitchen",
                "--camera",
                "wrist",
                "--pose",
                "2.75,4.6,90",
                "--arm",
                "0,103.13,-57.3,-34.38,0,0",
                "--out",
                str(out),
                "--width",
                "48",
                "--height",
                "36",
            ]
        )
        == 0
    )
    assert out.exists()
    assert main(["sim", "render", "kitchen", "--arm", "0,1,nan,0,0,0", "--out", str(out)]) == 2
    assert "--arm" in capsys.readouterr().err


def test_bad_world_and_bad_pose_are_clear_errors(tmp_path, capsys):
    bad = tmp_path / "w.yaml"
    bad.write_text(
        "name: w\nbounds: [[0, 0], [2, 2]]\nreceptacles:\n  - {name: t, kind: sofa, label: t, pose: [1, 1, 0], size: [1, 1, 1]}\n"
    )
    assert main(["sim", "show", str(bad), "--out", str(tmp_path / "x.png")]) == 2  # invalid input
    err = capsys.readouterr().err
    assert f"{bad}:4: receptacles.0.kind:" in err
    assert main(["sim", "render", "kitchen", "--pose", "1,2", "--out", str(tmp_path / "x.png")]) == 2
    assert "--pose" in capsys.readouterr().err
    assert main(["sim", "render", "kitchen", "--pose", "50,2,0", "--out", str(tmp_path / "x.png")]) == 2
    assert not (tmp_path / "x.png").exists()


def test_bench_sim_prints_the_headline_keys(capsys):
    assert main(["bench", "sim", "--seconds", "0.4", "--frames", "1", "--steps", "20", "--repeats", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "raycast_ms_320x240",
        "raycast_ms_640x480",
        "physics_step_us",
        "real_time_factor",
        "cast_only_ms_320x240_one_thread",
    ):
        assert out[key] > 0
    assert out["ray_threads"] >= 1
    runs = out["real_time_factor_runs"]
    assert len(runs) == 3 and out["real_time_factor"] == sorted(runs)[1]  # the median of the runs
