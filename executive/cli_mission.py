"""`geff run`, `geff task`, `geff validate`, `geff tree`, `geff schema`.

Errors go to stderr as `file:line: field: message` and the exit status is 1; nothing moves
unless the mission validated.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", help="world to run in (overrides the mission's `world`)")
    parser.add_argument("--seed", type=int, help="seed for the simulation (placements, noise)")
    parser.add_argument("--report", metavar="DIR",
                        help="write the run log and report here (default: runs/MISSION-NAME)")
    parser.add_argument("--robot", metavar="ROBOT.yaml",
                        help="hardware config: run on the real robot instead of the simulation")
    parser.add_argument("--perception", choices=("projection", "geff"),
                        help="perception backend (overrides the mission's perception.backend)")
    parser.add_argument("--rate", type=float, help="tree tick rate, Hz (overrides the mission's)")
    parser.add_argument("--max-time", type=float, help="give up after this many seconds of run time")
    parser.add_argument("--quiet", action="store_true", help="no live progress on the terminal")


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
    schema.add_argument("--plugins", default="", metavar="MODULE[,MODULE]",
                        help="also import these skill modules (as a mission's `plugins:` would)")
    schema.set_defaults(func=_schema)


def _print_issues(error: Exception) -> None:
    issues = getattr(error, "issues", None)
    if issues:
        for issue in issues:
            print(issue, file=sys.stderr)
    else:
        print(error, file=sys.stderr)


def _validate(args: argparse.Namespace) -> int:
    from executive.mission_loader import MissionError, load_mission

    failed = 0
    for name in args.files:
        try:
            mission = load_mission(name)
        except MissionError as exc:
            _print_issues(exc)
            failed += 1
            continue
        print(f"{name}: ok ({mission.name}: {' -> '.join(mission.step_names())})")
    return 1 if failed else 0


def _schema(args: argparse.Namespace) -> int:
    from executive.mission import mission_json_schema
    from skills.registry import PluginError, load_plugins

    try:
        load_plugins([m.strip() for m in args.plugins.split(",") if m.strip()])
    except PluginError as error:
        print(f"geff schema: {error}", file=sys.stderr)
        return 2

    print(json.dumps(mission_json_schema(), indent=2))
    return 0


def _load(path: str):  # type: ignore[no-untyped-def]
    from executive.mission_loader import MissionError, load_mission

    try:
        return load_mission(path)
    except MissionError as exc:
        _print_issues(exc)
        return None


def _tree(args: argparse.Namespace) -> int:
    from executive.tree import render_tree

    mission = _load(args.mission)
    if mission is None:
        return 1
    out = args.out
    if args.format == "svg" and out is None:
        out = str(Path(args.mission).with_suffix(".svg"))
    text, note = render_tree(mission, args.format, out)
    if text is not None:
        print(text)
    if note:
        print(note, file=sys.stderr)
    return 0


def _overrides(mission, args: argparse.Namespace):  # type: ignore[no-untyped-def]
    update = {}
    if args.world:
        update["world"] = args.world
    if args.seed is not None:
        update["seed"] = args.seed
    if args.rate:
        update["rate_hz"] = args.rate
    if getattr(args, "perception", None):
        update["perception"] = mission.perception.model_copy(update={"backend": args.perception})
    return mission.model_copy(update=update) if update else mission


def _task(args: argparse.Namespace) -> int:
    from executive.language import TaskParseError, mission_from_task
    from executive.mission_loader import mission_to_yaml

    try:
        mission = mission_from_task(args.text, world=args.world or "kitchen")
    except TaskParseError as exc:
        print(f"geff task: {exc}", file=sys.stderr)
        return 1
    mission = _overrides(mission, args)
    if args.dry_run:
        print(mission_to_yaml(mission), end="")
        return 0
    return _execute(mission, args)


def _run(args: argparse.Namespace) -> int:
    mission = _load(args.mission)
    if mission is None:
        return 1
    return _execute(_overrides(mission, args), args)


def _execute(mission, args: argparse.Namespace) -> int:  # type: ignore[no-untyped-def]
    import os

    from executive.runner import RunConfig, RunError, run_mission

    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # the packaged text model; never the network

    config = RunConfig(
        report_dir=Path(args.report) if args.report else Path("runs") / mission.name,
        robot_config=Path(args.robot) if args.robot else None,
        max_time=args.max_time,
        progress=not args.quiet,
    )
    try:
        result = run_mission(mission, config)
    except RunError as exc:
        print(f"geff run: {exc}", file=sys.stderr)
        return 1
    for phase in result.phases:
        took = f"{phase.duration:6.1f} s" if phase.duration is not None else "       -"
        why = f"  ({phase.reason})" if phase.reason else ""
        print(f"  {phase.index + 1} {phase.step:<16} {phase.status:<10} {took}{why}", file=sys.stderr)
    status = "succeeded" if result.success else f"failed: {result.reason}"
    print(f"mission '{mission.name}' {status} after {result.elapsed:.1f} s")
    if result.report_dir is not None:
        print(f"report: {result.report_dir / 'report.json'}")
    return 0 if result.success else 1
