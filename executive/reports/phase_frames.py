"""The head camera's frame at each phase change, for report.html (DIR/frames/*.jpg|png).

The frame is the last one the skills captured (`watch.CameraTap`), saved when a phase starts
and when it ends, downscaled to at most `max_width` pixels wide.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from executive.run.watch import RunWatcher, camera_taps


class PhaseFrames(RunWatcher):
    """Keeps (phase, status, t, rgb) at every phase status change; writes them at the end."""

    def __init__(self, directory: Path, max_width: int = 320) -> None:
        self.directory = directory
        self.max_width = max_width
        self.frames: list[dict[str, Any]] = []
        self._last: dict[int, str] = {}
        self._tree: Any = None
        self._taps: dict[str, Any] = {}

    def start(self, mission: Any, tree: Any, session: Any, log: Any) -> None:
        self._tree = tree
        self._taps = camera_taps(session.ctx)

    def after_tick(self, now: float, tree: Any, session: Any) -> None:
        for step in tree.steps:
            status = step.node.status.name
            if self._last.get(step.index, "INVALID") == status:
                continue
            self._last[step.index] = status
            tap = self._taps.get("head")
            frame = getattr(tap, "last", None)
            rgb = None if frame is None else _shrink(np.asarray(frame.rgb), self.max_width)
            self.frames.append({"phase": step.label, "status": status.lower(), "t": float(now), "rgb": rgb})

    def finish(self, result: Any) -> None:
        import matplotlib.image

        out = self.directory / "frames"
        out.mkdir(parents=True, exist_ok=True)
        index = []
        for i, item in enumerate(self.frames):
            entry = {k: v for k, v in item.items() if k != "rgb"}
            if item["rgb"] is not None:
                name = f"{i:03d}.png"
                matplotlib.image.imsave(out / name, item["rgb"])
                entry["file"] = f"frames/{name}"
            index.append(entry)
        (out / "index.json").write_text(json.dumps(index, indent=1) + "\n", encoding="utf-8")


def _shrink(rgb: np.ndarray, max_width: int) -> np.ndarray:
    """Every k-th pixel so the width is at most max_width (a thumbnail, no resampling library)."""
    step = max(1, int(np.ceil(rgb.shape[1] / max_width)))
    return np.ascontiguousarray(rgb[::step, ::step, :3])
