"""Checkpoints round-trip exactly and refuse configs or files they do not fit."""

from __future__ import annotations

import pytest
import torch

from perception.geff.checkpoint import CheckpointError, load_checkpoint, read_checkpoint, save_checkpoint
from perception.geff.config import GeffConfig
from perception.geff.model import GeffModel


def _sdf_at(model: GeffModel, tensors) -> torch.Tensor:  # type: ignore[no-untyped-def]
    cache = model.prepare(model.encode(tensors[0]))
    with torch.no_grad():
        return model.sdf(cache, cache.cloud.positions[:20] + 0.03)


def test_round_trip_gives_the_same_field_and_keeps_config_and_meta(small_config, tensors, tmp_path) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config)
    path = save_checkpoint(tmp_path / "a.pt", model, step=7, meta={"command": "geff perception train"})
    loaded, payload = load_checkpoint(path)
    assert loaded.config == small_config and payload["step"] == 7 and payload["meta"]["command"].startswith("geff")
    torch.testing.assert_close(_sdf_at(loaded, tensors), _sdf_at(model.eval(), tensors))


def test_half_precision_export_is_smaller_and_close(small_config, tensors, tmp_path) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config).eval()
    full = save_checkpoint(tmp_path / "full.pt", model)
    small = save_checkpoint(tmp_path / "small.pt", model, half=True)
    assert small.stat().st_size < 0.7 * full.stat().st_size
    loaded, _ = load_checkpoint(small)
    torch.testing.assert_close(_sdf_at(loaded, tensors), _sdf_at(model, tensors), atol=5e-3, rtol=5e-2)


def test_architecture_mismatch_is_a_clear_error(small_config, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = save_checkpoint(tmp_path / "a.pt", GeffModel(small_config))
    other = GeffConfig(**{**small_config.to_dict(), "hidden": 48, "loss": small_config.loss})
    with pytest.raises(CheckpointError, match=r"a\.pt: config mismatch.*hidden: 48 != 32"):
        load_checkpoint(path, expected=other)


def test_weights_that_do_not_fit_their_stored_config_are_rejected(small_config, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = save_checkpoint(tmp_path / "a.pt", GeffModel(small_config))
    payload = torch.load(path, weights_only=True)
    payload["config"]["hidden"] = 40
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="do not fit"):
        load_checkpoint(path)


@pytest.mark.parametrize("content", [b"not a checkpoint", None])
def test_missing_or_foreign_files_are_rejected(tmp_path, content) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "x.pt"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(CheckpointError, match="x.pt"):
        read_checkpoint(path)
    torch.save({"format": "something-else"}, path)
    with pytest.raises(CheckpointError, match="not a GeFF checkpoint"):
        read_checkpoint(path)
