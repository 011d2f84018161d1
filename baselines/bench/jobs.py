"""Running benchmark episodes: seeded jobs in parallel worker processes, with a progress bar."""

from __future__ import annotations

import json
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path


def run_jobs(
    episode: Callable[..., dict], jobs: list[dict], workers: int, out_dir: str | Path, desc: str
) -> list[dict]:
    """``episode(**job)`` for every job (``episode`` must be a module-level function, so that
    it pickles), in order; the results are also written to ``out_dir/results.json``."""
    from tqdm import tqdm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # Spawned, not forked: a child forked from a parent whose torch (OpenMP) thread pool or
    # GL context is live can deadlock, as bench rl's training workers did in the test suite.
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(episode, **job) for job in jobs]
        results = [f.result() for f in tqdm(futures, desc=desc, unit="episode")]
    (out / "results.json").write_text(json.dumps(results))
    return results
