"""Head-camera walks through the simulated worlds: GeFF's training and held-out views.

`geff perception train` and `geff perception views` draw their frames from here; the robot base is
placed directly (qpos + mj_forward), since training data needs views, not motion.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from drivers.camera import CameraIntrinsics, RGBDFrame
from sim.cameras import head_camera
from sim.catalog import BUILTIN_WORLDS, TWOROOM_PREFIX, load_world, tworoom_world
from sim.world import SimWorld
from sim.world_spec import WorldSpec


def world_names(spec: str) -> list[str]:
    """'builtin+N' -> the built-in worlds plus procedural:0..N-1; else a comma list of names."""
    spec = spec.strip()
    if spec.startswith("builtin"):
        extra = int(spec.split("+", 1)[1]) if "+" in spec else 0
        return list(BUILTIN_WORLDS) + [f"procedural:{i}" for i in range(extra)]
    names = [n.strip() for n in spec.split(",") if n.strip()]
    if not names:
        raise ValueError("no world named (an empty list)")
    return names


def load_named_world(name: str) -> WorldSpec:
    """`tworoom:SEED` (the held-out world type, `sim.catalog.tworoom_world`) or anything
    `sim.catalog.load_world` takes."""
    if name.startswith(TWOROOM_PREFIX):
        try:
            seed = int(name[len(TWOROOM_PREFIX) :])
        except ValueError:
            raise ValueError(f"world '{name}': the tworoom seed must be an integer") from None
        return tworoom_world(seed)
    return load_world(name)


def head_camera_walks(
    worlds: str, n_sequences: int, frames: int, seed: int, width: int = 160, height: int = 120, held_out: bool = False
) -> list[list[RGBDFrame]]:
    """Head-camera walks through the MuJoCo worlds: a random free pose, then small turns and steps.

    The robot base is placed directly (qpos + mj_forward): training data needs views, not motion.
    A pose is kept when most of the frame has depth and nothing is closer than 0.3 m.
    `held_out` draws from a different stream (for evaluation on views not trained on).
    """
    rng = np.random.default_rng(seed + (7919 if held_out else 0))
    names = world_names(worlds)
    intr = CameraIntrinsics.from_hfov(width, height, 87.0)
    out: list[list[RGBDFrame]] = []
    cache: dict[str, tuple[SimWorld, object]] = {}
    for s in range(n_sequences):
        name = names[s % len(names)]
        if name not in cache:
            world = SimWorld(load_named_world(name))
            cache[name] = (world, head_camera(world, intr, seed=seed + s))
        world, cam = cache[name]
        (x0, y0), (x1, y1) = world.spec.bounds
        qadr = world.built.base_qpos
        for _attempt in range(200):
            x, y, yaw = rng.uniform(x0 + 0.6, x1 - 0.6), rng.uniform(y0 + 0.6, y1 - 0.6), rng.uniform(-math.pi, math.pi)
            world.data.qpos[qadr] = [x, y, yaw]
            mujoco.mj_forward(world.model, world.data)
            f = cam.capture()
            valid = f.depth > 0
            if valid.mean() > 0.6 and np.percentile(f.depth[valid], 2) > 0.3:
                break
        seq = [f]
        step_yaw = rng.choice([-1.0, 1.0]) * math.radians(rng.uniform(5.0, 9.0))
        for _ in range(frames - 1):
            yaw += step_yaw
            x, y = x + 0.04 * math.cos(yaw), y + 0.04 * math.sin(yaw)
            world.data.qpos[qadr] = [x, y, yaw]
            mujoco.mj_forward(world.model, world.data)
            seq.append(cam.capture())
        out.append(seq)
    return out
