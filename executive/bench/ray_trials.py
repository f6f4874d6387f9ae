"""`geff bench missions --ray [ADDRESS]`: the evaluation's trials as Ray tasks.

    geff bench missions --ray                 # a local Ray instance, started here, one CPU a trial
    geff bench missions --ray auto            # the cluster this machine belongs to (`ray start`)
    geff bench missions --ray ray://HEAD:10001   # a remote cluster through Ray Client

Ray is an optional extra (`pip install '.[cluster]'`). Every trial is one task that runs
`executive.bench.missions._safe_trial` in a fresh worker process (`max_calls=1`), so a trial's
result does not depend on which trials a worker ran before it (a reused process would have
the earlier trials' text embeddings cached, batched differently). Results come back in the
plan's order, so the results file is the one `--jobs` writes, trial for trial. On a cluster every
node needs geff-mm installed in the same version (or pass `runtime_env` with a `working_dir`);
report folders (`--reports`) are written on the node that ran the trial.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

# Local instances stay small: the object store only carries trial descriptions and results.
_LOCAL_OBJECT_STORE_BYTES = 256 * 1024 * 1024


def _repo_root() -> str:
    """The folder holding the `executive` package (a source checkout's root)."""
    return str(Path(__file__).resolve().parents[2])


def run_trials(
    jobs: Sequence[tuple[Any, ...]],
    run_one: Callable[[tuple[Any, ...], int, int], Any],
    address: str | None = None,
    cpus: int | None = None,
) -> list[Any]:
    """Run `run_one(job, len(jobs), index)` for each of `jobs` as Ray tasks; results in job order.

    `run_one` must be a module-level function (Ray ships it to the workers by reference), e.g.
    `executive.bench.missions`' trial runner with the job tuples its `main` builds.

    address: None or "local" starts a local instance with `cpus` CPUs (default: all) and stops
    it afterwards; anything else is handed to `ray.init` (e.g. "auto", "ray://host:10001").
    """
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("--ray needs Ray: pip install 'geff-mm[cluster]'") from exc
    local = address in (None, "local")
    env = {"HF_HUB_OFFLINE": "1", "TRANSFORMERS_OFFLINE": "1"}
    if local:
        # The workers run on this machine: the same source tree and caches as this process.
        env["PYTHONPATH"] = os.pathsep.join(p for p in (_repo_root(), os.environ.get("PYTHONPATH", "")) if p)
        for name in ("GEFF_CACHE_DIR", "GEFF_TEXT_CACHE"):
            if name in os.environ:
                env[name] = os.environ[name]
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {
            "runtime_env": {"env_vars": env},
            "log_to_driver": True,
            "include_dashboard": False,
            "configure_logging": False,
        }
        if local:
            kwargs.update(num_cpus=cpus or os.cpu_count() or 1, object_store_memory=_LOCAL_OBJECT_STORE_BYTES)
            ray.init(**kwargs)
        else:
            ray.init(address=address, **kwargs)
    try:
        task = ray.remote(num_cpus=1, max_calls=1)(run_one)
        refs = [task.remote(job, len(jobs), i) for i, job in enumerate(jobs)]
        return list(ray.get(refs))
    finally:
        if started_here:
            ray.shutdown()
