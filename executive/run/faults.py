"""Network faults as a user feature: `geff run --faults loss=0.1,delay=5ms,corrupt=0.01`.

The spec is a comma-separated list of `key=value`:

    loss=P        drop each frame with probability P (0..1)
    corrupt=P     flip one random bit of each frame with probability P
    duplicate=P   send each frame twice with probability P
    delay=D       delay every frame by D (e.g. 5ms, 0.005s, 2-10ms for a uniform range)
    seed=N        the fault sequence's seed (default: the run's seed)

The faults apply in both directions of both driver links (B1 and Z1) of a simulated run,
through `drivers.transport_faults.FaultyTransport`, on the simulation clock: a run with one
seed and one fault spec is repeatable. The real robot's network is not touched.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from drivers.transport_faults import FaultConfig, FaultyTransport

ENV = "GEFF_SIM_FAULTS"  # how `geff bench missions --faults` reaches trials in worker processes
_DURATION = re.compile(r"^(?P<value>\d+(?:\.\d*)?|\.\d+)(?P<unit>ms|s)$")
MAX_DELAY_S = 1.0


class FaultSpecError(ValueError):
    """A `--faults` spec that does not parse; the message names the bad item."""


@dataclass(frozen=True)
class FaultSpec:
    """A parsed `--faults` spec: the per-direction FaultConfig and an optional seed."""

    config: FaultConfig
    seed: int | None = None
    text: str = ""


def _probability(key: str, value: str) -> float:
    try:
        p = float(value)
    except ValueError:
        raise FaultSpecError(f"--faults {key}={value}: not a number") from None
    if not (math.isfinite(p) and 0.0 <= p <= 1.0):
        raise FaultSpecError(f"--faults {key}={value}: a probability must be in [0, 1]")
    return p


def _duration(text: str) -> float:
    match = _DURATION.match(text.strip())
    if match is None:
        raise FaultSpecError(f"--faults delay={text}: expected a duration such as 5ms or 0.005s")
    seconds = float(match["value"]) * (1e-3 if match["unit"] == "ms" else 1.0)
    if seconds > MAX_DELAY_S:
        raise FaultSpecError(f"--faults delay={text}: at most {MAX_DELAY_S:g} s")
    return seconds


def _delay_range(value: str) -> tuple[float, float]:
    lo_text, sep, hi_text = value.partition("-")
    if not sep:
        d = _duration(value)
        return (d, d)
    unit = "ms" if hi_text.endswith("ms") else "s" if hi_text.endswith("s") else ""
    lo = _duration(lo_text if lo_text.endswith(("ms", "s")) else lo_text + unit)
    hi = _duration(hi_text)
    if lo > hi:
        raise FaultSpecError(f"--faults delay={value}: the range's low end is above its high end")
    return (lo, hi)


def parse_faults(text: str) -> FaultSpec:
    """`"loss=0.1,delay=5ms,corrupt=0.01"` -> FaultSpec; FaultSpecError naming the bad item."""
    values: dict[str, Any] = {}
    seen: set[str] = set()
    seed = None
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not value:
            raise FaultSpecError(f"--faults {item!r}: expected key=value (keys: loss, corrupt, duplicate, delay, seed)")
        if key in seen:
            raise FaultSpecError(f"--faults: {key} given twice")
        seen.add(key)
        if key == "loss":
            values["drop"] = _probability(key, value)
        elif key in ("corrupt", "duplicate"):
            values[key] = _probability(key, value)
        elif key == "delay":
            values["delay_s"] = _delay_range(value)
            values["delay"] = 1.0 if values["delay_s"][1] > 0 else 0.0
        elif key == "seed":
            if not value.isdigit():
                raise FaultSpecError(f"--faults seed={value}: expected a non-negative integer")
            seed = int(value)
        else:
            raise FaultSpecError(f"--faults: unknown key {key!r} (keys: loss, corrupt, duplicate, delay, seed)")
    if not values:
        raise FaultSpecError(f"--faults {text!r}: no fault given")
    return FaultSpec(FaultConfig(**values), seed, text)


def apply_faults(harness: Any, spec: FaultSpec, seed: int = 0) -> list[FaultyTransport]:
    """Wrap both driver links of a `sim.harness.SimHarness` (driver side, both directions);
    returns the wrappers (their `injected` counts say what happened)."""
    base_seed = spec.seed if spec.seed is not None else seed
    wrapped = []
    for k, driver in enumerate((harness.base, harness.arm)):
        link = FaultyTransport(driver.transport, harness.clock, tx=spec.config, rx=spec.config, seed=base_seed * 2 + k)
        driver.transport = link
        wrapped.append(link)
    return wrapped
