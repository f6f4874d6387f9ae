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

from executive.cli.exit_codes import Exit

# Modules that add top-level commands (`run`, `task`, `hw`, `sim`, ...).
COMMAND_MODULES = (
    "executive.cli.mission",
    "executive.cli.hw",
    "executive.cli.sim",
    "executive.cli.view",
)
# Modules that add `geff perception ...` subcommands.
PERCEPTION_MODULES = ("executive.cli.perception", "executive.cli.train")
# `geff bench NAME [args]` -> NAME's module exposes `main(argv) -> dict` (one JSON object).
BENCHES = {
    "drivers": "drivers.bench",
    "sim": "sim.bench",
    "perception": "perception.bench",
    "geff": "perception.geff.bench",
    "planning": "motion.bench",
    "executive": "executive.bench.tick",
    "missions": "executive.bench.missions",
}


def _optional_module(name: str):  # type: ignore[no-untyped-def]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name == name:
            return None
        raise


def version() -> str:
    """The installed distribution's version (the source tree's pyproject when not installed)."""
    from importlib import metadata

    try:
        return metadata.version("geff-mm")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def add_verbosity(parser: argparse.ArgumentParser, top: bool = False) -> None:
    """`-v` (repeatable) and `-q`; on subcommands they default to SUPPRESS so that a flag given
    before the command is not reset by the subparser's default."""
    default_v = 0 if top else argparse.SUPPRESS
    default_q = False if top else argparse.SUPPRESS
    taken = {s for a in parser._actions for s in a.option_strings}
    group = parser.add_argument_group("output") if not top else parser
    if not taken & {"-v", "--verbose"}:
        group.add_argument(
            "-v", "--verbose", action="count", default=default_v, help="more detail on stderr (-vv: debug)"
        )
    if not taken & {"-q", "--quiet"}:
        group.add_argument(
            "-q",
            "--quiet",
            action="store_true",
            default=default_q,
            help="warnings and errors only: no progress, no phase lines, no library bars",
        )


def _verbosity(args: argparse.Namespace) -> int:
    return -1 if getattr(args, "quiet", False) else int(getattr(args, "verbose", 0) or 0)


def _bench(args: argparse.Namespace) -> int:
    module_name = BENCHES[args.name]
    module = _optional_module(module_name)
    if module is None:
        print(f"geff bench: benchmark '{args.name}' is not available ({module_name})", file=sys.stderr)
        return Exit.CANNOT_START
    import os

    load_before = os.getloadavg()
    result = module.main(list(args.rest))
    # Every figure is wall time on a shared machine: say how loaded it was (1, 5, 15 min).
    result["load_avg"] = {"before": [round(x, 2) for x in load_before], "after": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="geff",
        description="Language-driven mobile manipulation on GeFF for a Unitree B1 + Z1.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    add_verbosity(parser, top=True)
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
    _add_verbosity_everywhere(parser)
    return parser


def _add_verbosity_everywhere(parser: argparse.ArgumentParser) -> None:
    """-v/-q on every (sub)command too, so `geff run M.yaml -q` works as `geff -q run M.yaml`."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in {id(c): c for c in action.choices.values()}.values():
                add_verbosity(child)
                _add_verbosity_everywhere(child)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # exits 2 on a bad argument, 0 on --help/--version
    from executive.cli.logs import configure

    configure(_verbosity(args))
    if not getattr(args, "func", None):
        parser.print_help()
        return Exit.INVALID_INPUT
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("geff: interrupted", file=sys.stderr)
        return Exit.INTERRUPTED
    except BrokenPipeError:  # `geff sim worlds | head`: the reader left; not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return Exit.SUCCESS


if __name__ == "__main__":
    sys.exit(main())
