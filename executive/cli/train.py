"""`geff perception train`: train the GeFF field on simulated sequences and write a checkpoint.

Frames come from the MuJoCo worlds (`sim/`, built-in and procedural) when the simulator's
cameras are available, otherwise from the analytic rooms in `perception.geff.synthetic`
(`--data` chooses). Source views are encoded, an adjacent novel view (or a source) supervises.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("train", help="train the GeFF neural field on simulated scenes")
    p.add_argument(
        "--out", required=True, metavar="CKPT.pt", help="resumable checkpoint (loss curve goes next to it as .png)"
    )
    p.add_argument("--steps", type=int, default=1200, help="total optimiser steps (default 1200)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--worlds",
        default="builtin+4",
        help="comma list of world names / procedural:SEED, or 'builtin+N' (all built-in plus N procedural)",
    )
    p.add_argument(
        "--data",
        choices=("auto", "sim", "synthetic"),
        default="auto",
        help="frame source: MuJoCo worlds, analytic rooms, or sim when available (default)",
    )
    p.add_argument("--sequences", type=int, default=24, help="frame sequences to draw (synthetic / per run)")
    p.add_argument("--frames", type=int, default=6, help="frames per sequence")
    p.add_argument("--rays", type=int, default=256, help="target rays per step")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument(
        "--max-minutes",
        type=float,
        default=float("inf"),
        help="training wall-time budget; stops and checkpoints when spent",
    )
    p.add_argument("--max-latents", type=int, default=512, help="latent points per frame (paper: 512)")
    p.add_argument(
        "--no-aux", action="store_true", help="ablation: no teacher features in the latents (paper eq. 4 off)"
    )
    p.add_argument(
        "--hard-fraction",
        type=float,
        default=0.5,
        help="share of training rays near depth discontinuities and borders (default 0.5)",
    )
    p.add_argument(
        "--unbounded",
        action="store_true",
        help="train rays over [near, 1.3 D + 0.3] as before, not within the latents' depth range",
    )
    p.add_argument(
        "--radius-floor", type=float, default=0.75, help="smallest g_geo patch radius in footprints (default 0.75)"
    )
    p.add_argument(
        "--no-edge-cut",
        action="store_true",
        help="g_geo patches without the learned straight edge (the first shipped model)",
    )
    p.add_argument("--device", default="auto", help="cpu, cuda or auto (default)")
    p.add_argument("--resume", action="store_true", help="continue from --out if it exists")
    p.add_argument("--export", metavar="SMALL.pt", help="also write a small float16 copy without optimiser state")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)

    v = sub.add_parser("views", help="write held-out simulated views (.npz) for `geff bench geff`")
    v.add_argument("--out", required=True, metavar="VIEWS.npz")
    v.add_argument(
        "--worlds",
        default="procedural:100,procedural:101,procedural:102,procedural:103",
        help="worlds not used for training (default: four unseen procedural worlds)",
    )
    v.add_argument("--views", type=int, default=8)
    v.add_argument("--seed", type=int, default=0)
    v.set_defaults(func=_views)


def _frame_sequences(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from perception.geff.dataset import synthetic_frame_sequences

    if args.data in ("auto", "sim"):
        try:
            import sim.cameras  # noqa: F401
            import sim.world  # noqa: F401
        except ImportError as exc:
            if args.data == "sim":
                raise SystemExit(
                    f"geff perception train: --data sim: the simulator's cameras are not available ({exc})"
                )
        else:
            return "sim", _walks(args.worlds, args.sequences, args.frames, args.seed)
    return "synthetic", synthetic_frame_sequences(args.sequences, args.frames, args.seed)


def _walks(worlds: str, sequences: int, frames: int, seed: int, held_out: bool = False):  # type: ignore[no-untyped-def]
    from sim.camera_walks import head_camera_walks

    try:
        return head_camera_walks(worlds, sequences, frames, seed, held_out=held_out)
    except ValueError as exc:
        raise SystemExit(f"geff perception: --worlds {worlds!r}: {exc}") from None


def _views(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from perception.geff.dataset import save_frames

    seqs = _walks(args.worlds, args.views, 1, args.seed, held_out=True)
    save_frames(args.out, [replace(s[0], frame_id=f"heldout-{i}-{s[0].frame_id}") for i, s in enumerate(seqs)])
    print(json.dumps({"out": args.out, "views": len(seqs), "worlds": args.worlds}))
    return 0


def _train(args: argparse.Namespace) -> int:
    import os
    from pathlib import Path

    import torch

    from perception.config import TeacherConfig
    from perception.encoders import make_teacher, make_text_encoder
    from perception.geff.checkpoint import CheckpointError, save_checkpoint
    from perception.geff.config import GeffConfig
    from perception.geff.dataset import prepare_sequences
    from perception.geff.model import GeffModel
    from perception.geff.train import ExamplePool, Trainer, TrainOptions, write_loss_curve

    if args.steps < 1 or args.rays < 8 or args.frames < 1 or args.sequences < 1:
        print("geff perception train: --steps, --rays, --frames and --sequences must be positive", file=sys.stderr)
        return 2
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    device = (
        "cuda"
        if args.device == "auto" and torch.cuda.is_available()
        else ("cpu" if args.device == "auto" else args.device)
    )
    try:
        torch.zeros(1, device=device)
    except (RuntimeError, AssertionError) as exc:  # torch raises AssertionError when built without CUDA
        print(f"geff perception train: --device {args.device}: not usable here ({exc})", file=sys.stderr)
        return 2
    torch.manual_seed(args.seed)
    text = make_text_encoder()
    teacher = make_teacher(TeacherConfig(), text)
    if not 0.0 <= args.hard_fraction <= 1.0:
        print("geff perception train: --hard-fraction must be in [0, 1]", file=sys.stderr)
        return 2
    try:
        config = GeffConfig(
            feature_dim=teacher.dim,
            aux_input=not args.no_aux,
            max_latents=args.max_latents,
            radius_floor=args.radius_floor,
            edge_cut=not args.no_edge_cut,
        )
    except ValueError as exc:
        print(f"geff perception train: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    source, sequences = _frame_sequences(args)
    data = prepare_sequences(sequences, teacher, config)
    data_s = time.perf_counter() - t0
    pool = ExamplePool(data)
    command = (
        "geff perception train " + " ".join(sys.argv[3:])
        if sys.argv[1:3] == ["perception", "train"]
        else "geff perception train"
    )
    options = TrainOptions(
        steps=args.steps,
        seed=args.seed,
        lr=args.lr,
        rays=args.rays,
        progress=not args.quiet,
        bounded=not args.unbounded,
        hard_fraction=args.hard_fraction,
        max_wall_s=60.0 * args.max_minutes,
        meta={
            "command": command,
            "data": source,
            "worlds": args.worlds,
            "teacher": teacher.name,
            "text": text.name,
            "frames": sum(len(s) for s in data),
        },
    )
    out = Path(args.out)
    try:
        if args.resume and out.exists():
            trainer = Trainer.resume(out, pool, options, device=device)
            if trainer.model.config.architecture_mismatch(config):
                print(
                    f"geff perception train: {out}: config mismatch: "
                    + "; ".join(trainer.model.config.architecture_mismatch(config)),
                    file=sys.stderr,
                )
                return 1
        else:
            trainer = Trainer(GeffModel(config).to(device), pool, options, out)
    except CheckpointError as exc:
        print(f"geff perception train: {exc}", file=sys.stderr)
        return 1
    trainer.run()
    trainer.save()
    curve = write_loss_curve(trainer.history, out.with_suffix(".png"))
    if args.export:
        save_checkpoint(
            args.export,
            trainer.model,
            step=trainer.step,
            history=trainer.history[-200:],
            meta=dict(options.meta, train_wall_s=round(trainer.elapsed_s, 1), seed=args.seed),
            half=True,
        )
    last = trainer.history[-50:]
    summary = {
        "out": str(out),
        "loss_curve": str(curve),
        "steps": trainer.step,
        "data": source,
        "train_wall_s": round(trainer.elapsed_s, 1),
        "data_prep_s": round(data_s, 1),
        "device": device,
        "final_losses_mean_last_50": {
            k: round(sum(h[k] for h in last) / len(last), 5) for k in last[-1] if k not in ("step",)
        },
    }
    print(json.dumps(summary, indent=2))
    return 0
