"""`geff perception train` end to end, frames files, and the Table III baselines."""

from __future__ import annotations

import numpy as np
import pytest

from executive.cli import main as geff
from perception.geff import synthetic
from perception.geff.bench import projection_depth
from perception.geff.checkpoint import load_checkpoint
from perception.geff.dataset import load_frames, save_frames


def test_train_command_writes_a_resumable_checkpoint_and_loss_curve(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "ckpt.pt"
    small = tmp_path / "small.pt"
    args = [
        "perception",
        "train",
        "--out",
        str(out),
        "--data",
        "synthetic",
        "--sequences",
        "1",
        "--frames",
        "3",
        "--rays",
        "32",
        "--quiet",
        "--max-latents",
        "64",
    ]
    assert geff(args + ["--steps", "2", "--export", str(small)]) == 0
    assert out.exists() and out.with_suffix(".png").exists() and small.stat().st_size < out.stat().st_size
    model, payload = load_checkpoint(out)
    assert payload["step"] == 2 and payload["meta"]["data"] == "synthetic" and model.config.max_latents == 64
    assert geff(args + ["--steps", "3", "--resume"]) == 0
    assert load_checkpoint(out)[1]["step"] == 3
    assert '"steps": 3' in capsys.readouterr().out
    # A resumed run must have the architecture it was trained with.
    assert geff(args + ["--steps", "4", "--resume", "--no-aux"]) == 1
    assert "config mismatch" in capsys.readouterr().err


def test_frames_files_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    frames = synthetic.orbit_sequence(synthetic.random_scene(1), 2, seed=1)
    save_frames(tmp_path / "v.npz", frames)
    back = load_frames(tmp_path / "v.npz")
    assert [f.frame_id for f in back] == [f.frame_id for f in frames]
    np.testing.assert_array_equal(back[1].depth, frames[1].depth)
    np.testing.assert_array_equal(back[1].segmentation.ids, frames[1].segmentation.ids)
    assert back[0].segmentation.labels == frames[0].segmentation.labels
    assert back[0].intrinsics == frames[0].intrinsics
    with pytest.raises(ValueError, match="no such frames file"):
        load_frames(tmp_path / "missing.npz")


def test_projection_baselines_are_exact_on_flat_depth_and_bilinear_beats_nearest_on_a_slope() -> None:
    flat = np.full((72, 96), 2.5, np.float32)
    for approx in projection_depth(flat, 512):
        np.testing.assert_allclose(approx, flat, atol=1e-6)
    rr, cc = np.mgrid[0:72, 0:96]
    slope = (1.0 + 0.03 * cc + 0.01 * rr).astype(np.float32)
    nearest, bilinear = projection_depth(slope, 512)
    e_near, e_bil = np.sqrt(np.mean((nearest - slope) ** 2)), np.sqrt(np.mean((bilinear - slope) ** 2))
    assert e_bil < 0.2 * e_near
