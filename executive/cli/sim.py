"""`geff sim ...`: look at the simulated worlds.

    geff sim worlds [--json]
    geff sim show WORLD --out top.png
    geff sim render WORLD --camera head|wrist --pose X,Y,YAW_DEG [--arm Q1_DEG,...,Q6_DEG] --out frame.png
                    [--width W --height H --seed N]

WORLD is a built-in name (see `geff sim worlds`), `procedural:SEED`, or a world YAML file.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    sim = subparsers.add_parser("sim", help="the simulated worlds: list, map, camera renders")
    sim_sub = sim.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    sim.set_defaults(func=lambda a: (sim.print_help(), 2)[1])

    worlds = sim_sub.add_parser("worlds", help="list the built-in worlds (name, area, receptacles, objects)")
    worlds.add_argument("--json", action="store_true", help="one JSON object instead of a table")
    worlds.set_defaults(func=_worlds)

    show = sim_sub.add_parser("show", help="a labelled top-down picture of a world")
    show.add_argument("world", help="built-in name, procedural:SEED, or a .yaml file")
    show.add_argument("--out", required=True, help="PNG file to write")
    show.set_defaults(func=_show)

    render = sim_sub.add_parser("render", help="render a camera frame: RGB, depth and segmentation side by side")
    render.add_argument("world", help="built-in name, procedural:SEED, or a .yaml file")
    render.add_argument("--camera", choices=("head", "wrist"), default="head")
    render.add_argument("--pose", help="robot pose X,Y,YAW (m, m, degrees); default: the world's start")
    render.add_argument(
        "--arm",
        help="Z1 joints q1,...,q6 (degrees, like every angle typed) to pose the arm first, e.g. for a wrist view",
    )
    render.add_argument("--out", required=True, help="PNG file to write")
    render.add_argument("--width", type=int, default=320)
    render.add_argument("--height", type=int, default=240)
    render.add_argument("--seed", type=int, default=0, help="camera noise seed")
    render.set_defaults(func=_render)


def _load(name: str) -> Any:
    from sim.catalog import load_world
    from sim.world_spec import WorldSpecError

    try:
        return load_world(name)
    except WorldSpecError as exc:
        for line in exc.lines():
            print(line, file=sys.stderr)
        return None


def _summary(world: Any) -> dict[str, Any]:
    from sim.object_library import resolve

    objects = [resolve(o, lambda n: (0, 0, 0, 1)) for o in world.objects]
    return {
        "name": world.name,
        "area_m2": round(world.area_m2, 1),
        "outdoor": world.outdoor,
        "receptacles": [r.label for r in world.receptacles],
        "objects": [o.label for o in objects],
        "placements": [_placement(world, spec, obj.label) for spec, obj in zip(world.objects, objects)],
        "people": [p.name for p in world.people],
        "scene_changes": [o.name for o in world.objects if o.appear_at],
        "description": world.description,
    }


def _placement(world: Any, spec: Any, label: str) -> dict[str, Any]:
    """Where one object starts: on which receptacle (its label), or free-standing at a pose."""
    on = world.receptacle(spec.on).label if spec.on is not None else None
    out: dict[str, Any] = {"object": label, "on": on}
    if on is None and spec.pose is not None:
        out["pose"] = list(spec.pose)
    if spec.appear_at:
        out["appears_at_s"] = spec.appear_at
    return out


def _where(placement: dict[str, Any]) -> str:
    text = placement["object"]
    if placement["on"] is not None:
        text += f" on {placement['on']}"
    elif "pose" in placement:
        text += f" at ({placement['pose'][0]:g}, {placement['pose'][1]:g})"
    if "appears_at_s" in placement:
        text += f" (appears at {placement['appears_at_s']:g} s)"
    return text


def _worlds(args: argparse.Namespace) -> int:
    from sim.catalog import BUILTIN_WORLDS, DEFAULT_WORLD

    rows = [_summary(_load(name)) for name in BUILTIN_WORLDS]
    if args.json:
        print(json.dumps({"default": DEFAULT_WORLD, "worlds": rows}, indent=2))
        return 0
    print(f"{'world':<14}{'area':>7}  receptacles, then each object and where it sits")
    for r in rows:
        mark = " (default)" if r["name"] == DEFAULT_WORLD else ""
        print(f"{r['name']:<14}{r['area_m2']:>5.0f}m²  {', '.join(r['receptacles'])}{mark}")
        for placement in r["placements"]:
            print(f"{'':<23}{_where(placement)}")
    print("also: procedural:SEED (a generated room), or a world YAML file")
    return 0


def _show(args: argparse.Namespace) -> int:
    world = _load(args.world)
    if world is None:
        return 2  # invalid input (executive.cli.exit_codes)
    from sim.pictures import top_down

    print(top_down(world, args.out))
    return 0


def _parse_pose(text: str) -> tuple[float, float, float] | None:
    parts = text.split(",")
    try:
        x, y, yaw = (float(p) for p in parts)
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        return None
    return x, y, yaw


def _render(args: argparse.Namespace) -> int:
    if args.width < 8 or args.height < 8 or args.width > 4096 or args.height > 4096:
        print(f"geff sim render: --width/--height must be 8..4096, got {args.width}x{args.height}", file=sys.stderr)
        return 2
    pose = None
    if args.pose is not None:
        pose = _parse_pose(args.pose)
        if pose is None:
            print(f"geff sim render: --pose: expected X,Y,YAW (three numbers), got '{args.pose}'", file=sys.stderr)
            return 2
    arm = None
    if args.arm is not None:
        try:
            arm = [float(v) for v in args.arm.split(",")]
        except ValueError:
            arm = []
        if len(arm) != 6 or not all(math.isfinite(v) for v in arm):
            print(
                f"geff sim render: --arm: expected six joint angles q1,...,q6 (degrees), got '{args.arm}'",
                file=sys.stderr,
            )
            return 2
    world = _load(args.world)
    if world is None:
        return 2  # invalid input (executive.cli.exit_codes)
    import mujoco
    import numpy as np

    from drivers.camera import CameraIntrinsics
    from sim.cameras import DEFAULT_HFOV_DEG, head_camera, wrist_camera
    from sim.pictures import frame_panels
    from sim.world import SimWorld

    sim = SimWorld(world)
    sim.step(0.2)  # let objects settle on their receptacles
    if pose is not None:
        x, y, yaw_deg = pose
        (x0, y0), (x1, y1) = world.bounds
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            print(f"geff sim render: --pose ({x}, {y}) is outside the world's bounds {world.bounds}", file=sys.stderr)
            return 2
        sim.data.qpos[sim.built.base_qpos] = (x, y, math.radians(yaw_deg))
        mujoco.mj_forward(sim.model, sim.data)
    if arm is not None:
        target = np.append(np.radians(arm), 0.0)
        sim.command_arm(target)
        sim.data.qpos[sim.built.arm_qpos] = sim._arm_target  # clipped to the joint ranges
        mujoco.mj_forward(sim.model, sim.data)
    k = CameraIntrinsics.from_hfov(args.width, args.height, DEFAULT_HFOV_DEG)
    make = head_camera if args.camera == "head" else wrist_camera
    frame = make(sim, intrinsics=k, seed=args.seed).capture()
    print(frame_panels(frame, args.out))
    return 0
