"""Training runs, reduces the loss, and teaches g_geo the right sign of space."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from perception.geff import rendering
from perception.geff.model import GeffModel
from perception.geff.train import ExamplePool, Trainer, TrainOptions, example_loss, write_loss_curve


def _loss_on(model, ex) -> float:  # type: ignore[no-untyped-def]
    gen = torch.Generator().manual_seed(123)  # the same rays and samples every time
    model.eval()
    return example_loss(model, ex, gen, n_rays=256)[1]["total"]


def test_a_few_steps_on_one_scene_reduce_the_loss(small_config, tensors, scene, tmp_path) -> None:  # type: ignore[no-untyped-def]
    model = GeffModel(small_config)
    pool = ExamplePool([tensors])
    trainer = Trainer(
        model,
        pool,
        TrainOptions(steps=15, seed=0, lr=3e-3, rays=128, progress=False, checkpoint_every=15),
        tmp_path / "c.pt",
    )
    ex = pool.sample(np.random.default_rng(5))
    before = _loss_on(model, ex)
    trainer.run()
    after = _loss_on(model, ex)
    assert after < 0.7 * before, (before, after)
    assert (tmp_path / "c.pt").exists() and (tmp_path / "c.png").stat().st_size > 1000
    # Trained a little, g_geo has the sign of the true SDF where the view observed space: + in
    # front of the measured surfaces, - just behind them (inside objects, behind walls).
    ft = tensors[1]
    cache = model.prepare(model.encode(ft))
    rows, cols = torch.nonzero(ft.depth > 0)[::5].T
    o, d = rendering.frame_rays(ft, rows, cols)
    z = ft.depth[rows, cols][:, None]
    u = torch.rand(len(z), 1, generator=torch.Generator().manual_seed(0)) * 0.6 + 0.3
    front, behind = o + d * (z * u), o + d * (z + 0.03)
    with torch.no_grad():
        s_front, s_behind = model.sdf(cache, front).numpy(), model.sdf(cache, behind).numpy()
    t_front, t_behind = scene.sdf(front.numpy().astype(np.float64)), scene.sdf(behind.numpy().astype(np.float64))
    assert float(np.mean(s_front[t_front > 0.05] > 0)) > 0.9
    assert float(np.mean(s_behind[t_behind < -0.01] < 0)) > 0.65


def test_training_is_seeded_and_resumes_where_it_stopped(small_config, tensors, tmp_path) -> None:  # type: ignore[no-untyped-def]
    def run(steps: int, out):  # type: ignore[no-untyped-def]
        torch.manual_seed(0)
        t = Trainer(
            GeffModel(small_config),
            ExamplePool([tensors]),
            TrainOptions(steps=steps, seed=1, rays=64, progress=False),
            out,
        )
        t.run()
        return t

    a, b = run(3, tmp_path / "a.pt"), run(3, tmp_path / "b.pt")
    # Same seed, same run (up to float summation order in multithreaded CPU kernels).
    assert [h["total"] for h in a.history] == pytest.approx([h["total"] for h in b.history], rel=1e-5)
    resumed = Trainer.resume(
        tmp_path / "a.pt", ExamplePool([tensors]), TrainOptions(steps=5, seed=1, rays=64, progress=False)
    )
    assert resumed.step == 3
    resumed.run()
    assert resumed.step == 5 and len(resumed.history) == 5


def test_loss_curve_png_is_written(tmp_path) -> None:  # type: ignore[no-untyped-def]
    hist = [{"step": i, "total": 1.0 / (i + 1), "depth": 0.5, "color": 0.1} for i in range(1, 40)]
    path = write_loss_curve(hist, tmp_path / "curve.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
