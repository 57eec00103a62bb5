"""The six pair features (issue 3, item 1; §2 of the paper) for N = 2330 samples
on the 64 × 64 analysis canvas, against the arithmetic floor and the numpy oracle.

Workloads: a random stack (alpha > 0 almost everywhere: nothing to skip, the
worst case) and the mouse clip's own library (``vsprite extract`` of
../shared/data/mouse_openfield_dlc.mp4, N = its sample count; alpha covers ≈ 8 %
of the canvas, which the kernel skips exactly).

Floor: the pixel kernel spends 13 flops per pixel pair — colour: 3 sub + 3 mul
+ 2 add + sqrt + min + mul + add; alpha: 1 add of that min (Σ|α_i − α_j| =
Σα_i + Σα_j − 2 Σ min) — on each of the N(N+1)/2 unordered pairs × 4096 pixels;
floor time = that count / the machine's sgemm rate (numpy float32 2048² matmul,
2·2048³ flops, best of 3, measured in the same process right before each timed
call, the best rate kept). Reference: the plain-numpy
oracle (``_kernels.pixel_terms_numpy`` + ``sample_terms_numpy``) on 16 rows × N
columns, extrapolated linearly to N rows (it computes every ordered pair).
Times are best of 3 (the issue's rule) with the median in the notes; the machine's
2 cores are shared with other engineers' work, so the best is the fair number.
"""
from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ._harness import DATA, in_child, median_time, row

STAGE = "features"
N, SIDE = 2330, 64
FLOPS_PER_PIXEL_PAIR = 13
ORACLE_ROWS = 16


def _arrays(folder: str | None, n: int, seed: int = 0):
    """(stack, velocity, area) of the library in ``folder``, or random of N samples."""
    if folder:
        from videosprites.library import SpriteLibrary

        lib = SpriteLibrary.load(Path(folder) / "sprites.h5")
        return lib.stack, lib.velocity, lib.area
    rng = np.random.default_rng(seed)
    stack = rng.integers(0, 256, (n, SIDE, SIDE, 4), dtype=np.uint8)
    return stack, rng.normal(size=(n, 2)) * 3, rng.random(n) * 2000


def time_pair_features(folder: str | None, n: int, repeat: int) -> dict:
    """Child process: wall times of ``pair_features`` (after one warm-up call),
    each right after a measurement of the sgemm rate (flop/s), so that both see
    the same share of the shared machine."""
    from videosprites.similarity.features import pair_features

    stack, velocity, area = _arrays(folder, n)
    pair_features(stack[:64], velocity[:64], area[:64])
    rates, times = [], []
    for _ in range(repeat):
        rates.append(sgemm_rate())
        times.append(median_time(lambda: pair_features(stack, velocity, area), repeat=1)[0])
    return {"times": times, "rates": rates, "n": int(stack.shape[0]), "overlap": _overlap(stack)}


def _overlap(stack: np.ndarray) -> float:
    """Mean fraction of the canvas in the alpha-support overlap of the kernel's tile pairs."""
    from videosprites.similarity import kernels as _kernels

    spans = _kernels.tile_spans(_kernels.alpha_spans(stack[..., 3].reshape(len(stack), -1)),
                                _kernels.TILE)
    t = _kernels.tile_starts(len(stack), len(stack), upper=True) // _kernels.TILE
    a, b = spans[t[:, 0]], spans[t[:, 1]]
    width = np.minimum(a[:, 1], b[:, 1]) - np.maximum(a[:, 0], b[:, 0])
    return float(width.clip(0).sum(axis=1).mean() / stack[0, ..., 0].size)


def time_compute_features(folder: str) -> float:
    """Child process: ``compute_features`` end to end (features, L2, HDF5 writes)."""
    from videosprites.similarity.features import compute_features

    t0 = time.perf_counter()
    compute_features(folder)
    return time.perf_counter() - t0


def sgemm_rate(repeat: int = 3) -> float:
    """float32 matmul flop/s of numpy's BLAS on 2048 × 2048, best of ``repeat``."""
    a = np.random.default_rng(1).random((2048, 2048), dtype=np.float32)
    a @ a
    _, times = median_time(lambda: a @ a, repeat=repeat)
    return 2 * 2048**3 / min(times)


def oracle_seconds(n: int, rows: int = ORACLE_ROWS) -> float:
    """The numpy oracle on ``rows`` rows × n columns of a random stack, scaled to n rows."""
    from videosprites.similarity import features, kernels as _kernels, pair_kernels as _pair_kernels

    stack, velocity, area = _arrays(None, n)
    x = features.planes(stack)
    side = (velocity, _pair_kernels.mean_colour_numpy(stack), area)
    head = tuple(a[:rows] for a in side)
    t0 = time.perf_counter()
    _kernels.pixel_terms_numpy(x[:rows], x)
    _pair_kernels.sample_terms_numpy(head, side, min_speed=0.1, neutral=np.pi / 2)
    return (time.perf_counter() - t0) * n / rows


def extract_mouse(folder: str) -> str | None:
    """``vsprite extract`` the mouse clip into ``folder``; None when the clip is absent."""
    video = DATA / "mouse_openfield_dlc.mp4"
    if not video.is_file():
        return None
    subprocess.run([sys.executable, "-m", "videosprites", "extract", str(video), "-o", folder, "-q"],
                   check=True)
    return folder


def _row(workload: str, child: dict, peak: int, floor: float, oracle: float | None, notes: str) -> dict:
    best, n = min(child["times"]), child["n"]
    pairs = n * (n + 1) / 2
    ref = f"numpy oracle {oracle:.0f} s (16 rows, extrapolated)" if oracle else ""
    return row(STAGE, workload, f"{best:.2f} s best of {len(child['times'])} "
               f"({pairs / best / 1e6:.2f} M unordered pairs/s)",
               ref, f"{oracle / best:.0f}×" if oracle else "", peak,
               f"median {statistics.median(child['times']):.2f} s; arithmetic floor {floor:.2f} s = "
               f"{100 * floor / best:.0f} % of ours; tile overlap {100 * child['overlap']:.0f} % "
               f"of the canvas; {notes}")


def _timed(folder: str | None, n: int, repeat: int) -> tuple[dict, int, float, str]:
    """Child timing of ``pair_features`` and the sgemm rate: (child result, peak
    bytes, floor seconds at the best rate, note on the rate)."""
    child, _, peak = in_child("benchmarks.bench_features:time_pair_features", folder=folder, n=n,
                              repeat=repeat)
    rate = max(child["rates"])
    floor = child["n"] * (child["n"] + 1) / 2 * SIDE**2 * FLOPS_PER_PIXEL_PAIR / rate
    return child, peak, floor, f"sgemm {rate / 1e9:.0f} GFLOP/s, {FLOPS_PER_PIXEL_PAIR} flops per pixel pair"


def run(quick: bool) -> list[dict]:
    n, repeat = (300, 1) if quick else (N, 3)
    child, peak, floor, note = _timed(None, n, repeat)
    rows = [_row(f"6 features, random stack N={n} at 64×64", child, peak, floor, oracle_seconds(n),
                 note)]
    if quick:
        return rows
    with tempfile.TemporaryDirectory() as tmp:
        if extract_mouse(tmp) is None:
            return rows
        child, peak, floor, note = _timed(tmp, 0, repeat)
        m = child["n"]
        rows.append(_row(f"6 features, mouse library N={m} at 64×64", child, peak, floor, None,
                         f"floor counts every canvas pixel; {note}"))
        elapsed, _, peak = in_child("benchmarks.bench_features:time_compute_features", folder=tmp)
        rows.append(row(STAGE, f"vsprite features, mouse N={m}", f"{elapsed:.2f} s", "", "", peak,
                        "compute_features end to end: features + L2 baseline + features.h5 "
                        "(6·N² + N² float32), one run"))
    return rows
