"""Watching a run without changing it: the runner's watcher interface and camera taps.

A watcher (the phase frames of report.html, the rerun recorder, the live page) gets

    start(mission, tree, session, log)   before the first tick
    after_tick(now, tree, session)       after every tick, with the run log's events so far
    finish(result)                       after the safe stop, before the report is written

and must never stop the run: the runner catches and logs what a watcher raises (`guarded`).
Frames are seen through `CameraTap`, a proxy on the session's cameras that hands every frame the
skills capture to listeners and keeps the last one. Nothing extra is captured: a watcher that
grabbed its own frames would draw camera noise and change a seeded run.
"""

from __future__ import annotations

import logging
from typing import Any, Callable

log = logging.getLogger("geff.watch")

FrameListener = Callable[[str, Any], None]


class RunWatcher:
    """No-op base: override what you need."""

    def start(self, mission: Any, tree: Any, session: Any, log: Any) -> None:
        pass

    def after_tick(self, now: float, tree: Any, session: Any) -> None:
        pass

    def finish(self, result: Any) -> None:
        pass


class CameraTap:
    """Forwards `capture()` to the camera it wraps; tells listeners and keeps the last frame."""

    def __init__(self, camera: Any, name: str) -> None:
        self.inner = camera
        self.tap_name = name
        self.last: Any = None
        self.listeners: list[FrameListener] = []

    def capture(self) -> Any:
        frame = self.inner.capture()
        self.last = frame
        for listener in list(self.listeners):
            try:
                listener(self.tap_name, frame)
            except Exception as error:  # a viewer must never break perception
                log.warning("frame listener failed: %s: %s", type(error).__name__, error)
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def camera_taps(ctx: Any) -> dict[str, CameraTap]:
    """The taps on `ctx`'s head and wrist cameras, installing them once."""
    taps: dict[str, CameraTap] = {}
    for attr, name in (("head_camera", "head"), ("wrist_camera", "wrist")):
        camera = getattr(ctx, attr, None)
        if camera is None:
            continue
        if not isinstance(camera, CameraTap):
            camera = CameraTap(camera, name)
            setattr(ctx, attr, camera)
        taps[name] = camera
    return taps


def guarded(watcher: Any, method: str, *args: Any) -> None:
    """Call `watcher.method(*args)`; a failure is logged, never raised (the run goes on)."""
    try:
        getattr(watcher, method)(*args)
    except Exception as error:
        log.warning("%s.%s failed: %s: %s", type(watcher).__name__, method, type(error).__name__, error)


class RunTexts:
    """The texts the run's own perception calls have used so far (from the run log's
    `perception` events): a watcher queries perception only with these.

    Why: the text encoder caches embeddings, and a batch's padding changes an embedding's last
    bits; a viewer that embedded a text first (alone) would change the run's later numbers."""

    def __init__(self) -> None:
        self.texts: set[str] = set()

    def __call__(self, record: dict[str, Any]) -> None:
        if record.get("event") != "perception":
            return
        for key in ("text", "part"):
            if isinstance(record.get(key), str):
                self.texts.add(record[key])
        for key in ("positives", "negatives"):
            self.texts.update(t for t in record.get(key) or [] if isinstance(t, str))
        self.texts.update(str(t) for t in (record.get("affordances") or {}))

    def allow(self, texts: Any) -> bool:
        """True when every text in `texts` has been used by the run already."""
        return all(t in self.texts for t in texts)
