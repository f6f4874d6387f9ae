"""`geff bench geff`: the paper's Table III, the auxiliary-input ablation, and latency.

Table III: each held-out view is encoded into at most 512 latent points and its depth is
rendered back from them (GeFF); the projection baselines keep the depth at the same <= 512
pixels and interpolate back (nearest, bilinear). Errors are against the view's own depth at the
model's working resolution, on the same seeded random 2,000 valid pixels per view for every
method (`--pixels 0` for all: same expectation, 3.5x the render time). `depth_l2_*` is the root-mean-square error (m);
`depth_mae_*` the mean absolute error (m) is given too, because the paper does not say which
L2 it reports; `depth_large_error_fraction_*` the share of rays off by more than 0.5 m, and
`depth_error_breakdown_geff` those rays by cause (`perception.geff.diagnostics`). GeFF renders
rays bounded by its latents' depth range (`GeffModel.ray_bounds`); at depth jumps between the
covering patches, only around the depth of the latent nearest the pixel in the image
(`--soft-silhouettes`: the whole range, as before). The same figures for a second
held-out set from a world type no training world has (two rooms split along y, furniture far
lower and taller than in training; `geff perception views --worlds tworoom:0,...`) are under
`tworoom`. `render_full_view_s_geff` encodes one view and renders depth at all its 160 x 120
pixels.

Ablation (paper eq. 4): the same measurements for a model trained without the teacher's
features in its latents, plus feature quality: the cosine between rendered and teacher
features, and the fraction of pixels whose rendered feature is closest to their true object's
label embedding among the view's labels.

Latency: integrate and query per frame, GeFF backend next to the projection backend, on this
machine's CPU, through the same `MapPerceptionService`. `frame_to_answer_s` = integrate + query.

Held-out views are MuJoCo frames from procedural worlds not used for training, stored in
`data/heldout_views.npz` (written by `geff perception views`; perception may not import sim).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from scipy.interpolate import NearestNDInterpolator, RegularGridInterpolator

from drivers.camera import RGBDFrame
from perception.geff import rendering
from perception.geff.checkpoint import load_checkpoint
from perception.geff.dataset import load_frames
from perception.geff.encoder import FrameTensors, grid_pixels, grid_shape, prepare_frame
from perception.geff.model import GeffModel

DATA = Path(__file__).with_name("data")


def render_view_depth(
    model: GeffModel,
    ft: FrameTensors,
    rows: np.ndarray,
    cols: np.ndarray,
    target: FrameTensors | None = None,
    hard_silhouettes: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Encode a view into latents and render depth (m) and accumulated opacity at pixels (rows,
    cols) of `target` (the same camera at another resolution; default: the view itself), with
    rays bounded by the latents' depth range (`GeffModel.ray_bounds`; hard_silhouettes: at depth
    jumps, around the depth of the latent nearest in the image)."""
    target = target or ft
    with torch.no_grad():
        cache = model.prepare(model.encode(ft))
        r, c = torch.as_tensor(rows), torch.as_tensor(cols)
        o, d = rendering.frame_rays(target, r, c)
        bounds = model.ray_bounds(cache, target.K, target.T_world_cam, target.hw, r, c, hard_silhouettes)
        out = model.render_inference(cache, o, d, appearance=False, features=False, bounds=bounds)
    return out.depth.numpy(), out.acc.numpy()


def render_full_view_s(
    model: GeffModel, frame: RGBDFrame, features: np.ndarray | None, repeats: int = 3, hard_silhouettes: bool = True
) -> tuple[float, float]:
    """Median wall and CPU time (s) to encode a frame and render depth at every pixel of the
    frame's own resolution (160 x 120 for the head camera)."""
    from dataclasses import replace

    ft = prepare_frame(frame, model.config, features)
    full = prepare_frame(
        frame, replace(model.config, image_height=frame.depth.shape[0], image_width=frame.depth.shape[1]), None
    )
    rr, cc = np.mgrid[0 : full.hw[0], 0 : full.hw[1]]
    times, cpu = [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        render_view_depth(model, ft, rr.ravel(), cc.ravel(), target=full, hard_silhouettes=hard_silhouettes)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(times), statistics.median(cpu)


def eval_pixels(depth: np.ndarray, count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A seeded random subset of valid pixels (all valid pixels when count is 0), the same for
    every method: an unbiased estimate of the full-image error at a fraction of the render cost."""
    rows, cols = np.nonzero(depth > 0)
    if 0 < count < len(rows):
        pick = np.sort(np.random.default_rng(seed).choice(len(rows), count, replace=False))
        rows, cols = rows[pick], cols[pick]
    return rows, cols


def projection_depth(depth: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Keep depth at the <= count grid pixels GeFF uses; interpolate back: (nearest, bilinear).

    Invalid samples are filled from the nearest valid sample before bilinear interpolation.
    """
    H, W = depth.shape
    gh, gw = grid_shape((H, W), count)
    rows, cols = (t.numpy() for t in grid_pixels((H, W), count))
    samples = depth[rows, cols]
    ok = samples > 0
    pts = np.stack([rows, cols], 1)[ok].astype(np.float64)
    rr, cc = np.mgrid[0:H, 0:W]
    query = np.stack([rr.ravel(), cc.ravel()], 1).astype(np.float64)
    nearest_fn = NearestNDInterpolator(pts, samples[ok])
    nearest = nearest_fn(query).reshape(H, W)
    filled = np.where(ok, samples, nearest_fn(np.stack([rows, cols], 1).astype(np.float64))).reshape(gh, gw)
    r_axis, c_axis = rows.reshape(gh, gw)[:, 0].astype(float), cols.reshape(gh, gw)[0].astype(float)
    bil = RegularGridInterpolator((r_axis, c_axis), filled, method="linear", bounds_error=False, fill_value=None)
    q = np.stack([np.clip(rr.ravel(), r_axis[0], r_axis[-1]), np.clip(cc.ravel(), c_axis[0], c_axis[-1])], 1)
    return nearest, bil(q).reshape(H, W)


LARGE_ERROR_M = 0.5  # a ray off by more than this hit a phantom surface or missed one


def _errors(pred: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """(RMSE, MAE, fraction off by > LARGE_ERROR_M), m, over predicted and reference depth."""
    e = pred - ref
    return float(np.sqrt(np.mean(e**2))), float(np.mean(np.abs(e))), float(np.mean(np.abs(e) > LARGE_ERROR_M))


def feature_quality(
    model: GeffModel,
    ft: FrameTensors,
    frame: RGBDFrame,
    label_vectors: dict[str, np.ndarray],
    teacher_map: np.ndarray,
    pixels: int = 1024,
    seed: int = 0,
) -> tuple[float, float]:
    """(mean cosine rendered vs teacher feature, label accuracy) on random valid pixels."""
    assert frame.segmentation is not None
    gen = torch.Generator().manual_seed(seed)
    valid = torch.nonzero(ft.depth > 0)
    pick = valid[torch.randint(valid.shape[0], (min(pixels, valid.shape[0]),), generator=gen)]
    rows, cols = pick[:, 0], pick[:, 1]
    with torch.no_grad():
        cache = model.prepare(model.encode(ft))
        o, d = rendering.frame_rays(ft, rows, cols)
        f = model.render_inference(cache, o, d, appearance=False, features=True).features.numpy()
    f = f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-9)
    t = teacher_map[rows.numpy(), cols.numpy()]
    t = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-9)
    cos = float(np.mean(np.sum(f * t, axis=1)))
    H, W = ft.hw
    h, w = frame.segmentation.ids.shape
    ids = frame.segmentation.ids[(rows.numpy() * h) // H, (cols.numpy() * w) // W]
    names = sorted({frame.segmentation.labels[int(i)][0] for i in np.unique(ids) if i >= 0})
    if not names:
        return cos, float("nan")
    L = np.stack([label_vectors[n] for n in names])
    best = np.array(names)[np.argmax(f @ L.T, axis=1)]
    truth = np.array([frame.segmentation.labels[int(i)][0] if i >= 0 else "" for i in ids])
    return cos, float(np.mean(best[ids >= 0] == truth[ids >= 0]))


def _latency(frames: Sequence[RGBDFrame], backend: str, text: Any, teacher: Any, geff: dict) -> dict[str, float]:
    from perception.config import PerceptionConfig
    from perception.service import MapPerceptionService, make_backend

    cfg = PerceptionConfig(backend=backend, geff=geff)
    service = MapPerceptionService(make_backend(cfg, text.dim, text, teacher), text, teacher, cfg)
    integ, query, cpu = [], [], []
    service.query(["mug"])  # warm the text cache: the paper's latency is per frame, not per new word
    for f in frames:
        c0 = time.process_time()
        t0 = time.perf_counter()
        service.integrate(f)
        t1 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        service.query(["mug"], ["wall", "floor"])
        t2 = time.perf_counter()
        integ.append(t1 - t0)
        query.append(t2 - t1)
    return {
        "integrate_ms": 1e3 * statistics.median(integ),
        "query_ms": 1e3 * statistics.median(query),
        "integrate_cpu_ms": 1e3 * statistics.median(cpu),
        "frame_to_answer_s": statistics.median([a + b for a, b in zip(integ, query)]),
        "points": len(service.backend.point_map()),
    }


def evaluate_views(
    frames: Sequence[RGBDFrame],
    models: dict[str, GeffModel],
    teacher: Any,
    label_vectors: dict[str, np.ndarray],
    pixels: int,
    hard_silhouettes: bool = True,
) -> dict[str, Any]:
    """Table III and feature quality on one set of held-out views. Keys: depth_l2_NAME (RMSE, m),
    depth_mae_NAME (m), depth_large_error_fraction_NAME (share of rays off by > 0.5 m) for the
    models and the nearest / bilinear baselines; feature cosine and label accuracy per model;
    depth_error_breakdown_geff: the large-error rays of the main model by cause (`diagnostics`)."""
    from perception.geff import diagnostics

    cfg = models["geff"].config
    err: dict[str, list[tuple[float, float, float]]] = {k: [] for k in ["nearest", "bilinear", *models]}
    feats: dict[str, list[tuple[float, float]]] = {k: [] for k in models}
    causes: tuple[list, list, list] = ([], [], [])
    for i, f in enumerate(frames):
        tf = teacher.features(f).features
        ref_ft = prepare_frame(f, cfg, None)
        ref = ref_ft.depth.numpy()
        rows, cols = eval_pixels(ref, pixels, seed=i)
        for name, model in models.items():
            ft = prepare_frame(f, model.config, tf if model.config.aux_input else None)
            depth, acc = render_view_depth(model, ft, rows, cols, hard_silhouettes=hard_silhouettes)
            err[name].append(_errors(depth, ref[rows, cols]))
            if name == "geff":
                c, overlap = diagnostics.classify(
                    depth,
                    ref[rows, cols],
                    acc,
                    rows,
                    cols,
                    diagnostics.ray_context(ref_ft, cfg.max_latents),
                    LARGE_ERROR_M,
                )
                causes[0].append(c), causes[1].append(overlap), causes[2].append(depth - ref[rows, cols])
            full = prepare_frame(f, model.config, tf)  # teacher map at working resolution, for scoring
            assert full.features is not None
            feats[name].append(
                feature_quality(model, ft, f, label_vectors, full.features.permute(1, 2, 0).numpy(), seed=i)
            )
        nearest, bilinear = projection_depth(ref, cfg.max_latents)
        err["nearest"].append(_errors(nearest[rows, cols], ref[rows, cols]))
        err["bilinear"].append(_errors(bilinear[rows, cols], ref[rows, cols]))

    mean = lambda xs: round(float(np.mean(xs)), 4)  # noqa: E731
    out: dict[str, Any] = {"views": len(frames)}
    for name in ("geff", "nearest", "bilinear"):
        out[f"depth_l2_{name}"] = mean([e[0] for e in err[name]])
    for name in ("geff", "nearest", "bilinear"):
        out[f"depth_mae_{name}"] = mean([e[1] for e in err[name]])
    for name in ("geff", "nearest", "bilinear"):
        out[f"depth_large_error_fraction_{name}"] = round(float(np.mean([e[2] for e in err[name]])), 5)
    out["depth_l2_ratio_geff_to_bilinear"] = round(out["depth_l2_geff"] / max(out["depth_l2_bilinear"], 1e-9), 3)
    out["feature_cosine_geff"] = mean([q[0] for q in feats["geff"]])
    out["label_accuracy_geff"] = mean([q[1] for q in feats["geff"]])
    summary = diagnostics.summarise(*causes)
    out["depth_error_breakdown_geff"] = {
        "large_fraction": summary["large_fraction"],
        **summary["exclusive"],
        "squared_error_share": summary["squared_error_share"],
    }
    if "geff_noaux" in models:
        out.update(
            {
                "ablation_no_aux_depth_l2": mean([e[0] for e in err["geff_noaux"]]),
                "ablation_no_aux_depth_mae": mean([e[1] for e in err["geff_noaux"]]),
                "ablation_no_aux_depth_large_error_fraction": round(
                    float(np.mean([e[2] for e in err["geff_noaux"]])), 5
                ),
                "ablation_no_aux_feature_cosine": mean([q[0] for q in feats["geff_noaux"]]),
                "ablation_no_aux_label_accuracy": mean([q[1] for q in feats["geff_noaux"]]),
            }
        )
    return out


def main(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="geff bench geff", description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", default=str(DATA / "geff_small.pt"))
    p.add_argument(
        "--ablation-checkpoint",
        default=str(DATA / "geff_small_noaux.pt"),
        help="model trained without the auxiliary teacher input ('' to skip)",
    )
    p.add_argument("--views", default=str(DATA / "heldout_views.npz"), help="held-out frames (.npz)")
    p.add_argument(
        "--views2",
        default=str(DATA / "heldout_tworoom.npz"),
        help="second held-out set, a world type not trained on ('' to skip); reported under 'tworoom'",
    )
    p.add_argument("--max-views", type=int, default=8)
    p.add_argument("--pixels", type=int, default=2000, help="evaluation pixels per view (0 = all)")
    p.add_argument("--no-latency", action="store_true")
    p.add_argument("--render-repeats", type=int, default=3, help="timed full-view renders (median)")
    p.add_argument(
        "--soft-silhouettes",
        action="store_true",
        help="render with the latents' full depth range at edges (the renderer before the hard choice)",
    )
    args = p.parse_args(argv)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    torch.set_grad_enabled(False)

    from dataclasses import replace

    from perception.config import TeacherConfig
    from perception.encoders import make_teacher, make_text_encoder

    def views(path: str, tag: str) -> list[RGBDFrame]:
        # Views from several walks may repeat a camera's frame ids; the service wants unique ones.
        return [
            replace(f, frame_id=f"{tag}-{i}-{f.frame_id}") for i, f in enumerate(load_frames(path)[: args.max_views])
        ]

    frames = views(args.views, "heldout")
    second = views(args.views2, "tworoom") if args.views2 else []
    text = make_text_encoder()
    teacher = make_teacher(TeacherConfig(), text)
    models = {"geff": load_checkpoint(args.checkpoint)[0]}
    if args.ablation_checkpoint and Path(args.ablation_checkpoint).exists():
        models["geff_noaux"] = load_checkpoint(args.ablation_checkpoint)[0]
    cfg = models["geff"].config
    labels = sorted({lab[0] for f in [*frames, *second] if f.segmentation for lab in f.segmentation.labels.values()})
    label_vectors = dict(zip(labels, text.encode(labels)))

    out: dict[str, Any] = {
        "views_file": str(args.views),
        "resolution": [cfg.image_height, cfg.image_width],
        "latent_points_per_view": int(np.prod(grid_shape((cfg.image_height, cfg.image_width), cfg.max_latents))),
        "eval_pixels_per_view": args.pixels,
        "paper_table3_l2": {"geff": 0.012, "nearest": 0.061, "bilinear": 0.040},
    }
    hard = not args.soft_silhouettes
    out["silhouettes"] = "hard" if hard else "soft"
    out.update(evaluate_views(frames, models, teacher, label_vectors, args.pixels, hard))
    if second:
        out["tworoom"] = {
            "views_file": str(args.views2),
            **evaluate_views(second, models, teacher, label_vectors, args.pixels, hard),
        }
    f0 = frames[0]
    wall, cpu = render_full_view_s(models["geff"], f0, teacher.features(f0).features, max(1, args.render_repeats), hard)
    out["render_full_view_s_geff"], out["render_full_view_cpu_s_geff"] = round(wall, 3), round(cpu, 3)
    out["render_full_view_size"] = [int(f0.depth.shape[1]), int(f0.depth.shape[0])]
    if not args.no_latency:
        geff_lat = _latency(frames, "geff", text, teacher, {"checkpoint": args.checkpoint, "device": "cpu"})
        proj_lat = _latency(frames, "projection", text, teacher, {})
        out.update(
            {
                "frame_to_answer_s": round(geff_lat["frame_to_answer_s"], 4),
                "integrate_ms_geff": round(geff_lat["integrate_ms"], 1),
                "query_ms_geff": round(geff_lat["query_ms"], 2),
                "integrate_ms_projection": round(proj_lat["integrate_ms"], 1),
                "query_ms_projection": round(proj_lat["query_ms"], 2),
                # CPU time of this process (all its threads) per integrate: what wall time would be
                # on an idle machine with one thread, since a shared CPU inflates wall time.
                "integrate_cpu_ms_geff": round(geff_lat["integrate_cpu_ms"], 1),
                "integrate_cpu_ms_projection": round(proj_lat["integrate_cpu_ms"], 1),
                "frame_to_answer_s_projection": round(proj_lat["frame_to_answer_s"], 4),
                "map_points_geff": geff_lat["points"],
                "map_points_projection": proj_lat["points"],
                "frame_size": [int(frames[0].depth.shape[1]), int(frames[0].depth.shape[0])],
            }
        )
    out.update(
        {
            "device": "cpu",
            "torch_threads": torch.get_num_threads(),
            "load_average": [round(x, 2) for x in os.getloadavg()],
        }
    )
    return out
