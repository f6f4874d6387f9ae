"""Live progress on the terminal (rich): current skill, run time, wall time, key facts.

Drawn on stderr, refreshed at most `refresh_hz` times per wall second (the simulation runs much
faster than real time; redrawing every tick would cost more than the physics). When stderr is
not a terminal, a line is printed per step change instead.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from executive.mission import Mission
from executive.tree import MissionTree


class Progress:
    """Context manager; `update(elapsed, session, log)` after each tick."""

    def __init__(self, mission: Mission, tree: MissionTree, enabled: bool = True, refresh_hz: float = 8.0) -> None:
        self.mission = mission
        self.tree = tree
        self.enabled = enabled
        self.min_wall = 1.0 / refresh_hz
        self._live: Any = None
        self._last_draw = 0.0
        self._last_step: str | None = None
        self._wall0 = time.monotonic()
        self._facts: dict[str, Any] = {}

    def __enter__(self) -> "Progress":
        if not self.enabled:
            return self
        from rich.console import Console

        self._console = Console(stderr=True)
        if self._console.is_terminal:
            from rich.live import Live

            self._live = Live(self._render(0.0), console=self._console, refresh_per_second=8, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._live is not None:
            self._live.update(self._render(self._elapsed))
            self._live.__exit__(*exc)
            self._live = None

    _elapsed = 0.0

    def update(self, elapsed: float, session: Any, log: Any) -> None:
        if not self.enabled:
            return
        self._elapsed = elapsed
        step = self.tree.current_step()
        label = step.label if step is not None else None
        wall = time.monotonic()
        changed = label != self._last_step
        if not changed and wall - self._last_draw < self.min_wall:
            return
        self._last_draw = wall
        try:
            self._facts = session.facts()
        except Exception as error:  # progress must never stop a run
            self._facts = {"facts": f"unavailable ({type(error).__name__})"}
        if self._live is not None:
            self._live.update(self._render(elapsed))
        elif changed and label is not None:
            print(f"[{elapsed:7.1f} s] {label}", file=sys.stderr)
        self._last_step = label

    def _render(self, elapsed: float) -> Any:
        from rich.table import Table

        table = Table(title=f"mission '{self.mission.name}' in {self.mission.world}", show_header=False,
                      expand=False, box=None)
        table.add_column(style="bold cyan")
        table.add_column()
        for step in self.tree.steps:
            status = step.node.status.name.lower()
            mark = {"running": "[yellow]▶ running", "success": "[green]✓ done", "failure": "[red]✗ failed"}.get(
                status, "[dim]· waiting")
            attempt = getattr(step.node, "attempt", 0)
            extra = f" (attempt {attempt})" if attempt > 1 else ""
            table.add_row(step.label, mark + extra)
        wall = time.monotonic() - self._wall0
        table.add_row("time", f"{elapsed:.1f} s run, {wall:.1f} s wall")
        for key, value in self._facts.items():
            table.add_row(key, str(value))
        return table
