"""The `geff` command line.

Each command group lives in its own `executive/cli_*.py` module exposing
`register(subparsers)`; handlers are `func(args) -> int` set with `set_defaults`. Command
modules import heavy libraries (torch, mujoco) inside handlers so `geff --help` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Sequence

# Modules that add top-level commands (`run`, `task`, `hw`, `sim`, ...).
COMMAND_MODULES = (
    "executive.cli_mission",
    "executive.cli_hw",
    "executive.cli_sim",
)
# Modules that add `geff perception ...` subcommands.
PERCEPTION_MODULES = ("executive.cli_perception", "executive.cli_geff")
# `geff bench NAME [args]` -> NAME's module exposes `main(argv) -> dict` (one JSON object).
BENCHES = {
    "drivers": "drivers.bench",
    "sim": "sim.bench",
    "perception": "perception.bench",
    "geff": "perception.geff.bench",
    "planning": "motion.bench",
    "executive": "executive.bench",
    "missions": "executive.bench_missions",
}


def _optional_module(name: str):  # type: ignore[no-untyped-def]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def _bench(args: argparse.Namespace) -> int:
    module_name = BENCHES[args.name]
    module = _optional_module(module_name)
    if module is None:
        print(f"geff bench: benchmark '{args.name}' is not available ({module_name})", file=sys.stderr)
        return 1
    import os

    load_before = os.getloadavg()
    result = module.main(list(args.rest))
    # Every figure is wall time on a shared machine: say how loaded it was (1, 5, 15 min).
    result["load_avg"] = {"before": [round(x, 2) for x in load_before],
                          "after": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="geff",
        description="Language-driven mobile manipulation on GeFF for a Unitree B1 + Z1.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = _optional_module(name)
        if module is not None:
            module.register(sub)

    perception = sub.add_parser("perception", help="the GeFF perception service and model")
    perception_sub = perception.add_subparsers(dest="perception_command", metavar="SUBCOMMAND")
    for name in PERCEPTION_MODULES:
        module = _optional_module(name)
        if module is not None:
            module.register(perception_sub)
    perception.set_defaults(func=lambda a: (perception.print_help(), 2)[1])

    bench = sub.add_parser("bench", help="benchmarks; each prints one JSON object")
    bench.add_argument("name", choices=sorted(BENCHES))
    bench.add_argument("rest", nargs=argparse.REMAINDER, help="arguments for the benchmark")
    bench.set_defaults(func=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("geff: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
