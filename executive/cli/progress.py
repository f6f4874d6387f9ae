"""Live progress on the terminal (rich): current skill, run time, wall time, key facts.

Drawn on stderr, refreshed at most `refresh_hz` times per wall second (the simulation runs much
faster than real time; redrawing every tick would cost more than the physics). When stderr is
not a terminal (CI, a pipe, a log file), lines go through the `geff.progress` logger instead: one
per step change and one every `line_every_s` wall seconds while a step runs (what it is doing,
run and wall time, the session's facts), and from a heartbeat thread when a single tick has run
that long (an arm plan on a loaded machine), so a log is never silent; `-q` hides them.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from executive.missions.model import Mission
from executive.run.tree import MissionTree

log = logging.getLogger("geff.progress")


class Progress:
    """Context manager; `update(elapsed, session, log)` after each tick."""

    def __init__(
        self,
        mission: Mission,
        tree: MissionTree,
        enabled: bool = True,
        refresh_hz: float = 8.0,
        line_every_s: float = 10.0,
        terminal: bool | None = None,
    ) -> None:
        self.mission = mission
        self.tree = tree
        self.enabled = enabled
        self.min_wall = 1.0 / refresh_hz
        self._live: Any = None
        self._last_draw = 0.0
        self._last_line = time.monotonic()
        self._last_tick = time.monotonic()
        self._stop = threading.Event()
        self.line_every_s = line_every_s  # wall s between lines when not on a terminal
        self._terminal = terminal  # None: ask rich whether stderr is a terminal
        self._last_step: str | None = None
        self._wall0 = time.monotonic()
        self._facts: dict[str, Any] = {}

    def __enter__(self) -> "Progress":
        if not self.enabled:
            return self
        from rich.console import Console

        self._console = Console(stderr=True)
        terminal = self._console.is_terminal if self._terminal is None else self._terminal
        if terminal:
            from rich.live import Live

            self._live = Live(self._render(0.0), console=self._console, refresh_per_second=8, transient=False)
            self._live.__enter__()
        elif self.line_every_s >= 1.0:  # shorter intervals are for tests of update()'s own lines
            self._heartbeat = threading.Thread(target=self._beat, name="geff-progress", daemon=True)
            self._heartbeat.start()
        return self

    def _beat(self) -> None:
        """Off a terminal: a line when one tick has run for `line_every_s` wall seconds without
        a line (a long plan or a loaded machine), so a log is never silent that long. Reads only
        what `update` last wrote, never the tree (the tick loop owns it)."""
        while not self._stop.wait(self.line_every_s / 2):
            wall = time.monotonic()
            if wall - self._last_line >= self.line_every_s and self._last_step is not None:
                self._last_line = wall
                log.info(
                    "[%7.1f s run, %6.1f s wall] %s (one tick for %.0f s)",
                    self._elapsed,
                    wall - self._wall0,
                    self._last_step,
                    wall - self._last_tick,
                )

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._live is not None:
            self._live.update(self._render(self._elapsed))
            self._live.__exit__(*exc)
            self._live = None

    _elapsed = 0.0

    def update(self, elapsed: float, session: Any, log: Any) -> None:
        if not self.enabled:
            return
        self._elapsed = elapsed
        self._last_tick = time.monotonic()
        step = self.tree.current_step()
        label = step.label if step is not None else None
        wall = time.monotonic()
        changed = label != self._last_step
        periodic = self._live is None and wall - self._last_line >= self.line_every_s
        if not changed and not periodic and wall - self._last_draw < self.min_wall:
            return
        self._last_draw = wall
        try:
            self._facts = session.facts()
        except Exception as error:  # progress must never stop a run
            self._facts = {"facts": f"unavailable ({type(error).__name__})"}
        if self._live is not None:
            self._live.update(self._render(elapsed))
        elif (changed or periodic) and label is not None:
            self._line(elapsed, label, wall, changed)
        self._last_step = label

    def _line(self, elapsed: float, label: str, wall: float, changed: bool) -> None:
        """One progress line for a log: the step, run and wall time, and the facts."""
        self._last_line = wall
        facts = ", ".join(f"{k} {v}" for k, v in self._facts.items())
        what = label if changed else f"{label} (running)"
        log.info("[%7.1f s run, %6.1f s wall] %s%s", elapsed, wall - self._wall0, what, f": {facts}" if facts else "")

    def _render(self, elapsed: float) -> Any:
        from rich.table import Table

        table = Table(
            title=f"mission '{self.mission.name}' in {self.mission.world}", show_header=False, expand=False, box=None
        )
        table.add_column(style="bold cyan")
        table.add_column()
        for step in self.tree.steps:
            status = step.node.status.name.lower()
            mark = {"running": "[yellow]▶ running", "success": "[green]✓ done", "failure": "[red]✗ failed"}.get(
                status, "[dim]· waiting"
            )
            attempt = getattr(step.node, "attempt", 0)
            extra = f" (attempt {attempt})" if attempt > 1 else ""
            table.add_row(step.label, mark + extra)
        wall = time.monotonic() - self._wall0
        table.add_row("time", f"{elapsed:.1f} s run, {wall:.1f} s wall")
        for key, value in self._facts.items():
            table.add_row(key, str(value))
        return table
