"""`geff run`, `geff task`, `geff validate`, `geff tree`, `geff schema`.

Errors go to stderr as `file:line: field: message` (control characters escaped) and the exit
status is 2 for invalid input (a mission, world, task text or override that does not
validate); nothing moves unless the mission, its world and the overrides validated. A run that
starts and fails exits 1. Exit statuses: `executive.cli.exit_codes.Exit`.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

from executive.cli.exit_codes import Exit, for_outcome
from executive.cli.terminal import printable

#: Exit status for input that does not validate (nothing ran).
EXIT_INVALID = Exit.INVALID_INPUT
#: `--max-time` range, s of run time (the mission-wide timeout's range).
MAX_TIME_RANGE = (0.1, 86_400.0)

log = logging.getLogger("geff.run")


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", help="world to run in (overrides the mission's `world`)")
    parser.add_argument("--seed", type=int, help="seed for the simulation (placements, noise)")
    parser.add_argument(
        "--report", metavar="DIR", help="write the run log and report here (default: runs/MISSION-NAME)"
    )
    parser.add_argument(
        "--robot", metavar="ROBOT.yaml", help="hardware config: run on the real robot instead of the simulation"
    )
    parser.add_argument(
        "--perception",
        choices=("projection", "geff"),
        help="perception backend (overrides the mission's perception.backend)",
    )
    parser.add_argument("--rate", type=float, help="tree tick rate, Hz (overrides the mission's)")
    parser.add_argument("--max-time", type=float, help="give up after this many seconds of run time")
    parser.add_argument(
        "--faults",
        metavar="SPEC",
        help="simulation only: network faults on the driver links, e.g. loss=0.1,delay=5ms,corrupt=0.01",
    )
    from executive.cli.view import add_view_options

    add_view_options(parser)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    run = sub.add_parser("run", help="run a mission file (simulation unless --robot)")
    run.add_argument("mission", metavar="MISSION.yaml")
    _add_run_options(run)
    run.set_defaults(func=_run)

    task = sub.add_parser("task", help='run a natural-language task, e.g. "grasp the mug by its handle"')
    task.add_argument("text", metavar='"TEXT"')
    task.add_argument("--dry-run", action="store_true", help="print the mission YAML it would run; no motion")
    _add_run_options(task)
    task.set_defaults(func=_task)

    validate = sub.add_parser("validate", help="check mission files; every error as file:line: field: message")
    validate.add_argument("files", nargs="+", metavar="FILE")
    validate.set_defaults(func=_validate)

    tree = sub.add_parser("tree", help="show the behaviour tree a mission becomes")
    tree.add_argument("mission", metavar="MISSION.yaml")
    tree.add_argument("--format", choices=("ascii", "dot", "svg"), default="ascii")
    tree.add_argument("--out", help="output file (default: stdout for ascii/dot, MISSION.svg for svg)")
    tree.set_defaults(func=_tree)

    schema = sub.add_parser("schema", help="print the JSON Schema of mission files")
    schema.add_argument(
        "--plugins",
        default="",
        metavar="MODULE[,MODULE]",
        help="also import these skill modules (as a mission's `plugins:` would)",
    )
    schema.set_defaults(func=_schema)


def _print_issues(error: Exception) -> None:
    issues = getattr(error, "issues", None)
    if issues:
        for issue in issues:
            print(printable(str(issue)), file=sys.stderr)
    else:
        print(printable(str(error)), file=sys.stderr)


def _validate(args: argparse.Namespace) -> int:
    from executive.missions.loader import MissionError, load_mission

    failed = 0
    for name in args.files:
        try:
            mission = load_mission(name)
        except MissionError as exc:
            _print_issues(exc)
            failed += 1
            continue
        print(printable(f"{name}: ok ({mission.name}: {' -> '.join(mission.step_names())})"))
    return Exit.INVALID_INPUT if failed else Exit.SUCCESS


def _schema(args: argparse.Namespace) -> int:
    from executive.missions.model import mission_json_schema
    from skills.registry import PluginError, load_plugins

    try:
        load_plugins([m.strip() for m in args.plugins.split(",") if m.strip()])
    except PluginError as error:
        print(f"geff schema: {error}", file=sys.stderr)
        return 2

    print(json.dumps(mission_json_schema(), indent=2))
    return 0


def _load(path: str, check_world: bool = True):  # type: ignore[no-untyped-def]
    from executive.missions.loader import MissionError, load_mission

    try:
        return load_mission(path, check_world=check_world)
    except MissionError as exc:
        _print_issues(exc)
        return None


def _tree(args: argparse.Namespace) -> int:
    from executive.run.tree import render_tree

    mission = _load(args.mission)
    if mission is None:
        return Exit.INVALID_INPUT
    out = args.out
    if args.format == "svg" and out is None:
        out = str(Path(args.mission).with_suffix(".svg"))
    text, note = render_tree(mission, args.format, out)
    if text is not None:
        print(text)
    if note:
        print(note, file=sys.stderr)
    return 0


class OverrideError(ValueError):
    """A command-line override does not validate; the message names the flag."""


def _override_value(field: str, flag: str, value: Any) -> Any:
    """`value` checked against the Mission field's own type and range (the same validation as
    in a mission file)."""
    from pydantic import TypeAdapter, ValidationError

    from executive.missions.model import Mission

    info = Mission.model_fields[field]
    try:
        from typing import Annotated

        return TypeAdapter(Annotated[info.annotation, info], config={"allow_inf_nan": False}).validate_python(value)
    except ValidationError as error:
        raise OverrideError(f"{flag} {value}: {error.errors()[0]['msg']}") from None


def _overrides(mission, args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The mission with the command line's overrides, each validated; OverrideError."""
    update: dict[str, Any] = {}
    if args.world is not None:
        update["world"] = _override_value("world", "--world", args.world)
    if args.seed is not None:
        update["seed"] = _override_value("seed", "--seed", args.seed)
    if args.rate is not None:
        update["rate_hz"] = _override_value("rate_hz", "--rate", args.rate)
    max_time = getattr(args, "max_time", None)
    if max_time is not None and not (math.isfinite(max_time) and MAX_TIME_RANGE[0] <= max_time <= MAX_TIME_RANGE[1]):
        raise OverrideError(
            f"--max-time {max_time}: must be a finite number of seconds in "
            f"[{MAX_TIME_RANGE[0]:g}, {MAX_TIME_RANGE[1]:g}]"
        )
    if getattr(args, "faults", None):
        from executive.run.faults import FaultSpecError, parse_faults

        if getattr(args, "robot", None):
            raise OverrideError("--faults: faults are injected in simulation only, not with --robot")
        try:
            args.fault_spec = parse_faults(args.faults)
        except FaultSpecError as error:
            raise OverrideError(str(error)) from None
    if getattr(args, "perception", None):
        update["perception"] = mission.perception.model_copy(update={"backend": args.perception})
    return mission.model_copy(update=update) if update else mission


def _checked(mission, args: argparse.Namespace, source: str, check_world: bool = True):  # type: ignore[no-untyped-def]
    """Overrides applied and (in simulation, when `check_world`) the world checked; None after
    printing why."""
    from executive.missions.loader import MissionError, check_mission_world

    try:
        mission = _overrides(mission, args)
        if check_world and not getattr(args, "robot", None):
            check_mission_world(mission, "--world" if args.world is not None else source)
    except OverrideError as error:
        print(printable(f"geff: {error}"), file=sys.stderr)
        return None
    except MissionError as error:
        _print_issues(error)
        return None
    return mission


def _task(args: argparse.Namespace) -> int:
    from executive.language.parser import TaskParseError, mission_from_task
    from executive.missions.loader import mission_to_yaml

    try:
        mission = mission_from_task(args.text, world=args.world or "kitchen")
    except TaskParseError as exc:
        print(printable(f"geff task: {exc}"), file=sys.stderr)
        return Exit.INVALID_INPUT
    mission = _checked(mission, args, "task")
    if mission is None:
        return Exit.INVALID_INPUT
    if args.dry_run:
        print(mission_to_yaml(mission), end="")
        return 0
    return _execute(mission, args)


def _run(args: argparse.Namespace) -> int:
    # The file's own world is checked with the file's lines; an overridden one after the overrides.
    own_world = args.world is None and not args.robot
    mission = _load(args.mission, check_world=own_world)
    if mission is None:
        return Exit.INVALID_INPUT
    mission = _checked(mission, args, args.mission, check_world=not own_world)
    if mission is None:
        return Exit.INVALID_INPUT
    return _execute(mission, args)


def _execute(mission, args: argparse.Namespace) -> int:  # type: ignore[no-untyped-def]
    import os

    from executive.run.runner import RunConfig, RunError, run_mission

    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # the packaged text model; never the network

    from executive.cli.view import build_watchers

    report_dir = Path(args.report) if args.report else Path("runs") / mission.name
    try:
        watchers = build_watchers(args, report_dir)
    except ValueError as exc:
        print(f"geff run: {exc}", file=sys.stderr)
        return Exit.INVALID_INPUT
    except (ImportError, OSError) as exc:  # rerun-sdk missing, the port taken
        print(f"geff run: cannot start: {exc}", file=sys.stderr)
        return Exit.CANNOT_START
    config = RunConfig(
        report_dir=report_dir,
        robot_config=Path(args.robot) if args.robot else None,
        max_time=args.max_time,
        progress=not args.quiet,
        faults=getattr(args, "fault_spec", None),
        watchers=watchers,
    )
    try:
        result = run_mission(mission, config)
    except RunError as exc:
        print(f"geff run: {exc}", file=sys.stderr)
        return Exit.CANNOT_START
    for phase in result.phases:
        took = f"{phase.duration:6.1f} s" if phase.duration is not None else "       -"
        why = f"  ({phase.reason})" if phase.reason else ""
        log.info("  %d %-16s %-10s %s%s", phase.index + 1, phase.step, phase.status, took, why)
    status = "succeeded" if result.success else f"failed: {result.reason}"
    print(f"mission '{mission.name}' {status} after {result.elapsed:.1f} s")
    if result.report_dir is not None:
        print(f"report: {result.report_dir / 'report.json'}")
    return for_outcome(result.outcome)
