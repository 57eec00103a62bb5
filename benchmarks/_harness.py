"""Shared timing and memory helpers for the benchmarks.

Each ``bench_<stage>.py`` defines ``run(quick: bool) -> list[dict]``; every row
has the keys of :data:`COLUMNS`. ``save_rows`` writes them to
``benchmarks/results/<stage>.json`` and the runner rebuilds ``docs/benchmarks.md``
from all result files, so one stage can be rerun alone.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import platform
import resource
import statistics
import time
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"
COLUMNS = ("stage", "workload", "ours", "reference", "ratio", "peak_mem", "notes")


def median_time(fn: Callable[[], Any], *, repeat: int = 3, warmup: int = 0) -> tuple[float, list[float]]:
    """Median and all wall times (s) of ``repeat`` calls of ``fn`` after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def _child(queue, target: str, kwargs: dict) -> None:
    module, name = target.rsplit(":", 1)
    fn = getattr(__import__(module, fromlist=[name]), name)
    t0 = time.perf_counter()
    result = fn(**kwargs)
    elapsed = time.perf_counter() - t0
    queue.put((result, elapsed, peak_rss()))


def peak_rss() -> int:
    """Peak resident memory (bytes) of this process's own address space: VmHWM,
    which exec resets (ru_maxrss would keep the forking parent's figure)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def in_child(target: str, **kwargs) -> tuple[Any, float, int]:
    """Run ``module:function(**kwargs)`` in a fresh (spawned) process and return
    (its result, wall seconds, peak RSS bytes of that process)."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, target, kwargs))
    proc.start()
    out = queue.get()
    proc.join()
    if proc.exitcode:
        raise RuntimeError(f"{target} failed with exit code {proc.exitcode}")
    return out


def machine() -> str:
    return f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}"


def fmt_mem(nbytes: float | None) -> str:
    return "" if nbytes is None else f"{nbytes / 2**20:.0f} MiB"


def row(stage: str, workload: str, ours: str, reference: str = "", ratio: str = "",
        peak_mem: float | None = None, notes: str = "") -> dict:
    return {"stage": stage, "workload": workload, "ours": ours, "reference": reference,
            "ratio": ratio, "peak_mem": fmt_mem(peak_mem), "notes": notes}


def save_rows(stage: str, rows: list[dict]) -> Path:
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{stage}.json"
    path.write_text(json.dumps({"machine": machine(), "date": time.strftime("%Y-%m-%d"),
                                "rows": rows}, indent=2) + "\n")
    return path
