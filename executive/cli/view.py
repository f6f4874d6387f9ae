"""Seeing a run: `--rerun`, `--rerun-serve` and `--serve` on `geff run|task`, and `geff replay`.

geff run M.yaml --rerun [FILE.rrd]     record with rerun (default DIR/run.rrd, DIR the report)
geff run M.yaml --rerun-serve          stream to a rerun viewer live (prints the URL)
geff run M.yaml --serve 127.0.0.1:8765 a live web page: tree statuses and the growing map
geff replay RUN_DIR [--web]            open DIR/run.rrd in the rerun viewer
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path
from typing import Any

from executive.cli.exit_codes import Exit


def add_view_options(parser: argparse.ArgumentParser) -> None:
    """The viewing options of `geff run` and `geff task`."""
    group = parser.add_argument_group("seeing the run")
    group.add_argument(
        "--rerun",
        nargs="?",
        const="",
        metavar="FILE.rrd",
        help="record the run for the rerun viewer (default: REPORT_DIR/run.rrd)",
    )
    group.add_argument(
        "--rerun-serve",
        action="store_true",
        help="stream the run live to a rerun viewer (gRPC; prints the URL to connect to)",
    )
    group.add_argument(
        "--serve",
        metavar="HOST:PORT",
        nargs="?",
        const="127.0.0.1:8765",
        help="a live web page of the run (tree statuses, the map); default 127.0.0.1:8765",
    )


def parse_endpoint(text: str) -> tuple[str, int]:
    """HOST:PORT (HOST defaults to 127.0.0.1) -> (host, port); ValueError saying what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"--serve: expected HOST:PORT, got '{text}'") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"--serve: port {number} is outside 0..65535")
    return host or "127.0.0.1", number


def build_watchers(args: argparse.Namespace, report_dir: Path) -> list[Any]:
    """The watchers the options ask for (imports rerun only when used)."""
    watchers: list[Any] = []
    if getattr(args, "rerun", None) is not None or getattr(args, "rerun_serve", False):
        from executive.reports.rerun_record import RerunRecorder

        path = None
        if args.rerun is not None:
            path = Path(args.rerun) if args.rerun else report_dir / "run.rrd"
        watchers.append(RerunRecorder(path=path, serve=bool(args.rerun_serve)))
    if getattr(args, "serve", None):
        from executive.reports.live_page import LivePage

        host, port = parse_endpoint(args.serve)
        watchers.append(LivePage(host, port))
    return watchers


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    replay = sub.add_parser("replay", help="open a run's rerun recording (RUN_DIR/run.rrd) in the rerun viewer")
    replay.add_argument("run_dir", metavar="RUN_DIR", help="a report directory, or an .rrd file")
    replay.add_argument("--web", action="store_true", help="serve rerun's web viewer instead of the native one")
    replay.set_defaults(func=_replay)


def replay_command(path: Path, web: bool) -> list[str]:
    """The command that opens `path` in rerun's viewer (the `rerun` CLI of rerun-sdk)."""
    return [sys.executable, "-m", "rerun", *(["--web-viewer"] if web else []), str(path)]


def _replay(args: argparse.Namespace) -> int:
    from executive.reports.rerun_record import replay_path

    try:
        path = replay_path(Path(args.run_dir))
    except FileNotFoundError as exc:
        print(f"geff replay: {exc}", file=sys.stderr)
        return Exit.INVALID_INPUT
    try:
        return subprocess.call(replay_command(path, args.web))
    except OSError as exc:
        print(f"geff replay: cannot start the rerun viewer: {exc}", file=sys.stderr)
        return Exit.CANNOT_START
