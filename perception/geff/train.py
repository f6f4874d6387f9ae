"""Training: encode source views, render an adjacent novel view (or a source itself), supervise.

`Trainer` runs seeded optimisation over an `ExamplePool` of frame sequences, shows a rich
progress bar, writes resumable checkpoints and a loss-curve PNG. Data sources (simulated
worlds, synthetic scenes) are the caller's: see `executive/cli/train.py`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from perception.geff import losses, rendering
from perception.geff.checkpoint import load_checkpoint, save_checkpoint
from perception.geff.config import GeffConfig
from perception.geff.encoder import FrameTensors
from perception.geff.model import GeffModel


@dataclass(frozen=True)
class TrainingExample:
    """Source views (encoded) and a target view (rendered and compared)."""

    sources: tuple[FrameTensors, ...]
    target: FrameTensors


class ExamplePool:
    """Examples from sequences of adjacent frames: sources i and i+2, target i+1 (novel view) or,
    with probability `p_reconstruct`, one of the sources (what Table III measures)."""

    def __init__(self, sequences: Sequence[Sequence[FrameTensors]], p_reconstruct: float = 0.5) -> None:
        self.sequences = [list(s) for s in sequences if len(s) >= 1]
        if not self.sequences:
            raise ValueError("ExamplePool: no frame sequences given")
        self.p_reconstruct = p_reconstruct

    def sample(self, rng: np.random.Generator) -> TrainingExample:
        seq = self.sequences[int(rng.integers(len(self.sequences)))]
        if len(seq) < 3:
            i = int(rng.integers(len(seq)))
            return TrainingExample((seq[i],), seq[i])
        i = int(rng.integers(len(seq) - 2))
        sources = (seq[i], seq[i + 2])
        if rng.random() < self.p_reconstruct:
            return TrainingExample(sources, sources[int(rng.integers(2))])
        return TrainingExample(sources, seq[i + 1])


def hard_pixels(ft: FrameTensors, max_latents: int) -> torch.Tensor:
    """(H, W) bool: valid pixels near a depth discontinuity or the image border, where the large
    depth errors are (see `diagnostics`)."""
    from perception.geff.diagnostics import ray_context

    ctx = ray_context(ft, max_latents)
    hard = torch.as_tensor(ctx.discontinuity | ctx.border, device=ft.depth.device)
    return hard & (ft.depth > 0)


def sample_training_rays(
    ft: FrameTensors, n: int, gen: torch.Generator, hard: torch.Tensor | None = None, hard_fraction: float = 0.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Random pixels with valid depth, (rows, cols); `hard_fraction` of them drawn from the
    `hard` mask (H, W) when it has pixels: rays where the error is."""
    valid = torch.nonzero(ft.depth > 0)
    if valid.shape[0] == 0:
        raise ValueError("training target has no valid depth")
    n = min(n, valid.shape[0])
    n_hard = 0
    parts = []
    if hard is not None and hard_fraction > 0:
        hp = torch.nonzero(hard)
        if hp.shape[0]:
            n_hard = int(round(n * hard_fraction))
            parts.append(hp[torch.randint(hp.shape[0], (n_hard,), generator=gen).to(hp.device)])
    parts.append(valid[torch.randint(valid.shape[0], (n - n_hard,), generator=gen).to(valid.device)])
    pick = torch.cat(parts)
    return pick[:, 0], pick[:, 1]


def training_samples(
    depth: torch.Tensor,
    config: GeffConfig,
    gen: torch.Generator,
    n_uniform: int = 16,
    n_surface: int = 16,
    bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
    n_front: int = 2,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Samples along training rays (R, S) and the depth leftover opacity goes to (R,).

    Without bounds: stratified in [near, 1.3 D + 0.3], leftover at far. With the latents'
    per-ray bounds (lo, hi) (`GeffModel.ray_bounds`, what inference samples): `n_front`
    stratified in [near, lo'] (free space, keeps the SDF positive there), `n_uniform` in
    [lo', hi'] with [lo', hi'] = [lo, hi] widened to hold D +- 0.1 m, leftover at hi'. Plus
    Gaussian samples around the measured depth D (iSDF): the surface band is where the SDF and
    opacity must be sharp.
    """
    R = depth.shape[0]
    dev = depth.device
    sig = torch.cat([torch.full((n_surface // 2,), 0.02), torch.full((n_surface - n_surface // 2,), 0.08)])
    t_s = depth[:, None] + torch.randn(R, n_surface, generator=gen).to(dev) * sig.to(dev)
    if bounds is None:
        far = torch.clamp(depth * 1.3 + 0.3, max=config.far)
        t_u = rendering.uniform_between(torch.full_like(depth, config.near), far, n_uniform, gen)
        background = torch.full_like(depth, config.far)
        t = torch.cat([t_u, t_s.clamp(config.near, config.far)], dim=1)
    else:
        lo = torch.minimum(bounds[0], depth - 0.1).clamp_min(config.near)
        hi = torch.maximum(bounds[1], depth + 0.1).clamp_max(config.far)
        t_f = rendering.uniform_between(torch.full_like(depth, config.near), lo, n_front, gen)
        t_u = rendering.uniform_between(lo, hi, n_uniform, gen)
        background = hi
        t = torch.cat([t_f, t_u, torch.minimum(t_s.clamp_min(config.near), hi[:, None])], dim=1)
    return torch.sort(t, dim=1).values, background


def example_loss(
    model: GeffModel,
    ex: TrainingExample,
    gen: torch.Generator,
    n_rays: int = 256,
    n_eikonal: int = 256,
    bounded: bool = True,
    hard_fraction: float = 0.5,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The weighted objective for one example and its parts (floats, for logging).

    bounded: sample rays as inference does, within the latents' depth range (`ray_bounds`).
    hard_fraction: share of rays drawn near depth discontinuities and the image border.
    """
    cfg = model.config
    dev = model.device
    cloud = None
    for src in ex.sources:
        c = model.encode(src, jitter=gen)
        cloud = c if cloud is None else cloud.union(c)
    assert cloud is not None
    cache = model.prepare(cloud)
    tgt = ex.target.to(dev)
    hard = hard_pixels(tgt, cfg.max_latents) if hard_fraction > 0 else None
    rows, cols = sample_training_rays(tgt, n_rays, gen, hard, hard_fraction)
    rows, cols = rows.to(dev), cols.to(dev)
    o, d = rendering.frame_rays(tgt, rows, cols)
    gt_depth = tgt.depth[rows, cols]
    bounds = None
    if bounded:
        with torch.no_grad():
            bounds = model.ray_bounds(cache, tgt.K, tgt.T_world_cam, tgt.hw, rows, cols)
    # Bounded rays need fewer uniform samples: the range is narrow except at silhouettes.
    t, background = training_samples(
        gt_depth, cfg, gen, n_uniform=10 if bounded else 16, n_surface=12 if bounded else 16, bounds=bounds
    )
    want_feat = tgt.features is not None
    out = model.render(cache, o, d, t, appearance=True, features=want_feat, background=background)
    normals = losses.depth_normals(tgt)[rows, cols]
    d_cam_norm = torch.linalg.norm(d, dim=-1)
    cos = (normals @ torch.tensor([0.0, 0.0, 1.0], device=dev)).abs()
    # |d| cos(theta) with theta between the ray and the normal: (d_cam . n) / |d| * |d|.
    d_cam = d @ tgt.T_world_cam[:3, :3]
    cos = ((d_cam * normals).sum(-1).abs() / d_cam_norm).where(normals.norm(dim=-1) > 0.5, torch.ones_like(cos))
    scale = d_cam_norm * cos.clamp_min(0.2)
    parts = {
        "color": torch.mean((out.colour - tgt.rgb[:, rows, cols].T) ** 2),
        "depth": torch.mean((out.depth - gt_depth) ** 2),
        "sdf": losses.sdf_loss(out.sdf, out.t, gt_depth, scale),
        "hole": torch.mean((1.0 - out.acc).clamp_min(0.0) ** 2),
    }
    if cfg.proposal:
        flat = out.points.reshape(-1, 3)
        prior = model.geometry.prior(cache, flat, cache.index.query(flat)).reshape(out.sdf.shape)
        parts["proposal"] = losses.sdf_loss(prior, out.t, gt_depth, scale)
    pts = out.points.reshape(-1, 3)
    pick = torch.randint(pts.shape[0], (n_eikonal,), generator=gen).to(dev)
    x = pts[pick].detach().requires_grad_(True)
    s = model.sdf(cache, x)
    (g,) = torch.autograd.grad(s.sum(), x, create_graph=True)
    parts["eikonal"] = losses.eikonal_loss(g)
    if want_feat:
        parts["feature"] = losses.feature_loss(out.features, tgt.features[:, rows, cols].T)
    w = cfg.loss
    total = sum(getattr(w, k) * v for k, v in parts.items())
    logged = {k: float(v.detach()) for k, v in parts.items()}
    logged["total"] = float(total.detach())
    return total, logged


@dataclass
class TrainOptions:
    """steps: total optimiser steps (a resumed run continues up to this). lr: Adam learning rate.
    rays: target rays per step. checkpoint_every: steps between checkpoints. bounded /
    hard_fraction: see `example_loss`."""

    steps: int = 2000
    seed: int = 0
    lr: float = 1e-3
    rays: int = 256
    checkpoint_every: int = 100
    bounded: bool = True
    hard_fraction: float = 0.5
    max_wall_s: float = float("inf")  # stop (and checkpoint) after this much training time
    progress: bool = True
    meta: dict = field(default_factory=dict)


class Trainer:
    """Owns the model, optimiser, RNGs and history; `run` trains and checkpoints to `out`."""

    def __init__(self, model: GeffModel, pool: ExamplePool, options: TrainOptions, out: str | Path) -> None:
        self.model, self.pool, self.options, self.out = model, pool, options, Path(out)
        self.optimizer = torch.optim.Adam(model.parameters(), lr=options.lr)
        self.step = 0
        self.history: list[dict[str, float]] = []
        self.elapsed_s = 0.0
        self._seed_rngs(options.seed)

    def _seed_rngs(self, seed: int) -> None:
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator().manual_seed(seed)

    @classmethod
    def resume(cls, path: str | Path, pool: ExamplePool, options: TrainOptions, device: str = "cpu") -> "Trainer":
        """Continue from a checkpoint written by `run` (weights, optimiser, step, history)."""
        model, payload = load_checkpoint(path, device=device)
        model.train()
        trainer = cls(model, pool, options, path)
        if payload.get("optimizer"):
            trainer.optimizer.load_state_dict(payload["optimizer"])
        trainer.step = int(payload["step"])
        trainer.history = list(payload["history"])
        trainer.elapsed_s = float(payload["meta"].get("train_wall_s", 0.0))
        trainer._seed_rngs(options.seed + trainer.step)  # fresh but reproducible stream after resume
        return trainer

    def _progress(self) -> float:
        """Fraction of the run done: by steps or by the wall-time budget, whichever is further."""
        return min(max(self.step / max(self.options.steps, 1), self.elapsed_s / self.options.max_wall_s), 1.0)

    def _lr(self) -> float:
        # Cosine decay to 10 %: a short CPU budget benefits from settling at the end.
        frac = self._progress()
        return self.options.lr * (0.1 + 0.45 * (1 + math.cos(math.pi * frac)))

    def train_step(self) -> dict[str, float]:
        self.model.train()
        for g in self.optimizer.param_groups:
            g["lr"] = self._lr()
        loss, parts = example_loss(
            self.model,
            self.pool.sample(self.rng),
            self.gen,
            self.options.rays,
            bounded=self.options.bounded,
            hard_fraction=self.options.hard_fraction,
        )
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), 1.0)
        self.optimizer.step()
        self.step += 1
        parts["step"] = self.step
        parts["sharpness"] = float(self.model.sharpness.detach())
        self.history.append(parts)
        return parts

    def save(self, path: str | Path | None = None, half: bool = False, with_optimizer: bool = True) -> Path:
        meta = dict(self.options.meta, train_wall_s=round(self.elapsed_s, 1), seed=self.options.seed)
        return save_checkpoint(
            path or self.out,
            self.model,
            step=self.step,
            history=self.history,
            optimizer=self.optimizer if with_optimizer else None,
            meta=meta,
            half=half,
        )

    def run(self, on_step: Callable[[dict[str, float]], None] | None = None) -> list[dict[str, float]]:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        with Progress(
            TextColumn("geff train"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.fields[info]}"),
            disable=not self.options.progress,
        ) as bar:
            task = bar.add_task("train", total=self.options.steps, completed=self.step, info="")
            while self.step < self.options.steps and self.elapsed_s < self.options.max_wall_s:
                t0 = time.perf_counter()
                parts = self.train_step()
                self.elapsed_s += time.perf_counter() - t0
                bar.update(task, completed=self.step, info=f"loss {parts['total']:.4f} depth {parts['depth']:.4f}")
                if on_step:
                    on_step(parts)
                if (
                    self.step % self.options.checkpoint_every == 0
                    or self.step == self.options.steps
                    or self.elapsed_s >= self.options.max_wall_s
                ):
                    self.save()
                    write_loss_curve(self.history, self.out.with_suffix(".png"))
        return self.history


def write_loss_curve(history: list[dict[str, float]], path: str | Path) -> Path:
    """Loss parts against step (log scale, smoothed over 20 steps) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4))
    steps = np.array([h["step"] for h in history])
    for key in ("total", "color", "depth", "sdf", "hole", "proposal", "eikonal", "feature"):
        vals = np.array([h.get(key, np.nan) for h in history], dtype=float)
        if np.all(np.isnan(vals)):
            continue
        k = min(20, len(vals))
        smooth = np.convolve(np.nan_to_num(vals), np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1 :], smooth, label=key)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (20-step mean)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
