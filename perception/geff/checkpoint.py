"""Checkpoint IO: model weights plus the config they were trained with, checked on load."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from perception.geff.config import GeffConfig
from perception.geff.model import GeffModel

FORMAT = "geff-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: the message names the file and what is wrong."""


def save_checkpoint(
    path: str | Path,
    model: GeffModel,
    *,
    step: int = 0,
    history: list[dict[str, float]] | None = None,
    optimizer: torch.optim.Optimizer | None = None,
    meta: dict[str, Any] | None = None,
    half: bool = False,
) -> Path:
    """Write atomically (temp file + rename). `half` stores float16 weights (shipping size)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: (v.half() if half and v.is_floating_point() else v).cpu() for k, v in model.state_dict().items()}
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "config": model.config.to_dict(),
        "model": state,
        "step": int(step),
        "history": list(history or []),
        "meta": dict(meta or {}),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw payload, validated for format and version."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt files
        raise CheckpointError(f"{path}: not a readable torch checkpoint ({exc})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(
            f"{path}: not a GeFF checkpoint (format field is {payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r})"
        )
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {payload.get('version')!r}, this code reads {VERSION}")
    return payload


def load_checkpoint(
    path: str | Path, expected: GeffConfig | None = None, device: str | torch.device = "cpu"
) -> tuple[GeffModel, dict[str, Any]]:
    """Model (eval mode) and payload. With `expected`, architecture fields must match."""
    payload = read_checkpoint(path)
    try:
        config = GeffConfig.from_dict(payload["config"], where=f"{path}: config")
    except (TypeError, ValueError) as exc:
        raise CheckpointError(str(exc)) from exc
    if expected is not None:
        diff = expected.architecture_mismatch(config)
        if diff:
            raise CheckpointError(f"{path}: config mismatch (expected vs checkpoint): " + "; ".join(diff))
    model = GeffModel(config)
    state = {k: v.float() if v.is_floating_point() else v for k, v in payload["model"].items()}
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatch
        raise CheckpointError(f"{path}: weights do not fit the config: {exc}") from exc
    if missing or unexpected:
        raise CheckpointError(
            f"{path}: weights do not fit the config: missing {sorted(missing)[:5]}, unexpected {sorted(unexpected)[:5]}"
        )
    model.to(device).eval()
    return model, payload
