"""Scale (issue 6): candidate pruning + exact features + T on synthetic libraries
of 5,000 and 20,000 samples and on the mouse clip, each beside the dense N×N
path (run where it fits, extrapolated from a timed slice where it does not);
Dask LocalCluster(2) against the local run; beam search and value tables on
the 20,000-sample library.

Libraries come from ``vsprite synth`` at 160×120 (quick to make and extract)
and are cached in ``/tmp/vsprites-bench/s<N>``; every stage after extraction
runs in a fresh folder under ``/tmp/vsprites-bench/scale-work``, each
pipeline in a fresh process (peak memory = its VmHWM).
"""
from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ._harness import DATA, fmt_mem, in_child, median_time, row

STAGE = "scale"
CACHE = Path("/tmp/vsprites-bench")
WORK = CACHE / "scale-work"
#: Candidates per sample (the default of ``vsprite features --candidates``).
K = 300
#: Transitions kept per sample for the search rows (about the mouse graph's mean degree).
K_BEST = 12
#: ≈ 260 px ≈ 10 s of output at the synthetic fish's median 0.85 px/frame, 30 fps.
MAZE = "30,30 130,30 130,90 30,90"


def _cli(*args) -> None:
    subprocess.run([sys.executable, "-m", "videosprites", *map(str, args), "-q"], check=True)


def library(frames: int) -> Path:
    """Cached folder with ``sprites.h5`` (and the pose CSV) of a synthetic clip."""
    folder = CACHE / f"s{frames}"
    if not (folder / "sprites.h5").is_file():
        _cli("synth", "-o", folder / "fish.mp4", "--frames", frames, "--size", "160x120")
        _cli("extract", folder / "fish.mp4", "-o", folder)
    return folder


def mouse_library() -> Path | None:
    folder = CACHE / "scale-mouse"
    video = DATA / "mouse_openfield_dlc.mp4"
    if not (folder / "sprites.h5").is_file():
        if not video.is_file():
            return None
        _cli("extract", video, "-o", folder)
    return folder


def fresh(src: Path, name: str) -> Path:
    """An empty work folder holding a copy of ``src``'s ``sprites.h5``."""
    folder = WORK / name
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    shutil.copy(src / "sprites.h5", folder / "sprites.h5")
    return folder


def pipeline(folder: str, dense: bool, truth: str | None = None, k_best: int | None = None,
             k: int | None = K) -> dict:
    """features (dense or k candidates) → labels (truth, else rough estimator) →
    train, then T alone again from the trained classifier; seconds per stage
    (run in a child)."""
    from videosprites.similarity.features import compute_features
    from videosprites.project.learn import label_folder
    from videosprites.project.learn import train
    from videosprites.similarity.candidates import compute_candidates

    t = [time.perf_counter()]
    compute_features(folder) if dense else compute_candidates(folder, k=k)
    t.append(time.perf_counter())
    label_folder(folder, truth=truth)
    t.append(time.perf_counter())
    report = train(folder, k_best=k_best)
    t.append(time.perf_counter())
    build_t(folder, dense, k_best)
    t.append(time.perf_counter())
    return {"features": t[1] - t[0], "labels": t[2] - t[1], "train": t[3] - t[2], "T": t[4] - t[3],
            "total": t[3] - t[0], "edges": report["graph"]["edges"],
            "auc": report["held_out"]["learned"]["auc"], "k": None if dense else _k_used(folder)}


def _k_used(folder: str) -> int:
    import h5py

    from videosprites._store import params_of

    with h5py.File(Path(folder) / "candidates.h5", "r") as f:
        return params_of(f)["k"]


def build_t(folder: str, dense: bool, k_best: int | None):
    """D and T from the folder's features and trained classifier, as ``train`` builds them."""
    from videosprites._store import read_json
    from videosprites.similarity.features import load_features
    from videosprites.library import SpriteLibrary
    from videosprites.similarity.metric import TransitionClassifier, distance, transition_graph
    from videosprites.similarity.candidate_graph import SparseSource

    clf = TransitionClassifier.from_json(read_json(Path(folder) / "metric.json"))
    lib = SpriteLibrary.load(Path(folder) / "sprites.h5", stack=False)
    if dense:
        return transition_graph(lib, *distance(clf, load_features(folder)[0]), k_best=k_best)
    return SparseSource(folder, lib).graph(clf, k_best)[0]


def agreement(dense_folder: Path, pruned_folder: Path) -> float:
    """Share of the dense T's best-50 transitions per row that the candidates keep,
    both graphs made with the dense run's classifier."""
    from videosprites._store import read_json
    from videosprites.similarity.graph import TransitionGraph
    from videosprites.library import SpriteLibrary
    from videosprites.similarity.metric import TransitionClassifier
    from videosprites.similarity.candidate_graph import agreement as share, transition_graph
    from videosprites.similarity.candidates import open_candidates

    clf = TransitionClassifier.from_json(read_json(dense_folder / "metric.json"))
    lib = SpriteLibrary.load(pruned_folder / "sprites.h5", stack=False)
    with open_candidates(pruned_folder) as f:
        pruned, _ = transition_graph(f, lib.has_next(), clf)
    return share(TransitionGraph.load(dense_folder / "transitions.h5"), pruned, best=50)


def dense_rate(folder: str, rows: int = 512) -> float:
    """Unordered pairs/s of the dense feature kernel on ``rows`` rows × all samples."""
    from videosprites.similarity.features import pair_features_block
    from videosprites.library import SpriteLibrary

    lib = SpriteLibrary.load(Path(folder) / "sprites.h5")
    r = slice(0, rows)
    args = (lib.stack[r], lib.stack, lib.velocity[r], lib.velocity, lib.area[r], lib.area)
    pair_features_block(*(a[:64] if k % 2 == 0 else a for k, a in enumerate(args)))  # compile
    seconds, _ = median_time(lambda: pair_features_block(*args), repeat=1)
    return rows * lib.n / seconds


def _compare(name: str, src: Path, truth: str | None, repeat: int, ks=(K,)) -> list[dict]:
    """Pruned (each K of ``ks``; None: ``sparse.default_k``) vs dense on one library:
    features + T time, peak memory, agreement. The runs alternate (dense, then each
    K, ``repeat`` times), each in a fresh process; medians by features + T."""
    runs = {v: [] for v in ("dense", *ks)}
    for _ in range(repeat):
        for v in runs:
            folder = fresh(src, f"{name}-{'dense' if v == 'dense' else f'pruned-{v}'}")
            out, _, mem = in_child("benchmarks.bench_scale:pipeline", folder=str(folder), dense=v == "dense",
                                   truth=truth, k=None if v == "dense" else v)
            runs[v].append({**out, "ft": out["features"] + out["T"], "mem": mem, "folder": folder})
    (d, *pruned) = (sorted(r, key=lambda o: o["ft"])[len(r) // 2] for r in runs.values())
    labels = "truth" if truth else "rough-estimator"
    each = f"{'median of ' + str(repeat) if repeat > 1 else 'one run'} each, alternating"
    return [row(STAGE, f"{name} N={_n(src)}: features + D/T, pruned K={p['k']}"
                f"{' (default)' if k is None else ''} vs dense N×N",
                f"{p['ft']:.2f} s", f"{d['ft']:.2f} s dense", f"{d['ft'] / p['ft']:.1f}×", p["mem"],
                f"best-50 agreement {100 * agreement(d['folder'], p['folder']):.2f} % (target ≥ 99 %, same "
                f"classifier); pruned: features {p['features']:.2f} s + T {p['T']:.2f} s, {p['edges']} edges; "
                f"dense: features {d['features']:.2f} s + D, T {d['T']:.2f} s, {d['edges']} edges, peak "
                f"{fmt_mem(d['mem'])}; with {labels} labels and the whole `vsprite train` (report, ROC): "
                f"pruned {p['total']:.1f} s, dense {d['total']:.1f} s; {each}")
            for k, p in zip(ks, pruned)]


def _n(folder: Path) -> int:
    import h5py

    with h5py.File(folder / "sprites.h5", "r") as f:
        return int(f["frame"].shape[0])


def _large(src: Path, truth: str) -> tuple[list[dict], Path]:
    """The 20,000-sample pipeline against the extrapolated dense path."""
    folder = fresh(src, "large")
    out, _, mem = in_child("benchmarks.bench_scale:pipeline", folder=str(folder), dense=False, truth=truth,
                           k_best=K_BEST)
    rate, _, _ = in_child("benchmarks.bench_scale:dense_rate", folder=str(folder))
    n = _n(src)
    dense_s = n * (n + 1) / 2 / rate
    return [row(STAGE, f"synthetic N={n}: pruning + exact features (K={K}) + truth labels + T",
                f"{out['total']:.0f} s", f"≥ {dense_s:.0f} s dense features alone (kernel rate "
                f"{rate / 1e6:.2f} M pairs/s on 512 rows, extrapolated; features.h5 would be "
                f"{28 * n * n / 2**30:.1f} GiB)", f"{dense_s / out['total']:.1f}×", mem,
                f"target ≤ 600 s, peak < 8 GB; features {out['features']:.0f} s, labels {out['labels']:.0f} s, "
                f"train {out['train']:.0f} s (T capped at {K_BEST} per sample), {out['edges']} edges, "
                f"held-out AUC {out['auc']:.3f}; one run")], folder


def _timed_runs(src: Path, name: str, repeat: int, **options) -> tuple[list[float], Path]:
    """Wall seconds of ``repeat`` compute_candidates runs, each on a fresh copy
    (copied outside the clock), and the last folder."""
    from videosprites.similarity.candidates import compute_candidates

    times = []
    for _ in range(repeat):
        folder = fresh(src, name)
        t0 = time.perf_counter()
        compute_candidates(folder, **options)
        times.append(time.perf_counter() - t0)
    return times, folder


def dask_rows(src: Path, repeat: int = 3) -> list[dict]:
    """compute_candidates on a LocalCluster(2) (started beforehand) vs locally,
    median of ``repeat`` runs each; the first Dask run also loads the code on
    the fresh workers and is reported apart."""
    from distributed import Client, LocalCluster

    from videosprites.similarity.candidates import load_candidates

    block = 512
    local, local_dir = _timed_runs(src, "dask-local", repeat, k=K, block=block)
    t0 = time.perf_counter()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster):
        start = time.perf_counter() - t0
        remote, remote_dir = _timed_runs(src, "dask-remote", repeat, k=K, block=block,
                                         dask=cluster.scheduler_address)
    a, b = load_candidates(local_dir), load_candidates(remote_dir)
    diff = float(np.abs(a.features - b.features).max() / max(np.abs(a.features).max(), 1e-30))
    blocks = -(-_n(src) // block)
    t_local, t_dask = statistics.median(local), statistics.median(remote)
    return [row(STAGE, f"candidates K={K} of N={_n(src)} on Dask LocalCluster(2 workers × 1 thread) "
                f"vs local (2 numba threads), {blocks} blocks of {block}", f"{t_dask:.1f} s",
                f"{t_local:.1f} s local", f"{t_dask / t_local:.2f}× local", notes=
                f"target ≤ 1.5×; overhead {(t_dask - t_local) / blocks:+.2f} s per block (descriptor search, "
                f"transfers, each worker reading sprites.h5 once); median of {repeat}: Dask "
                + ", ".join(f"{t:.1f}" for t in remote) + " s (the first on fresh workers, which load "
                "the code then), local " + ", ".join(f"{t:.1f}" for t in local)
                + f" s; cluster start {start:.1f} s not included; max relative difference {diff:.1e}")]


def search_rows(folder: Path) -> list[dict]:
    """Beam 50,000 and the value tables on the large library's graph."""
    ours, _, mem = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=MAZE, beam=50_000,
                            selection="threshold")
    ref, _, _ = in_child("benchmarks.bench_beam:search", folder=str(folder), maze=MAZE, beam=50_000,
                         selection="argpartition")
    out_s = ours["frames"] / 30.0
    tables, _, t_mem = in_child("benchmarks.bench_control:_tables_job", folder=str(folder))
    return [row(STAGE, f"beam 50,000 on {ours['alive']} alive samples, "
                f"{ours['edges']} transitions, maze → {ours['frames']} frames ({out_s:.1f} s at 30 fps)",
                f"{ours['seconds']:.1f} s ({out_s / ours['seconds']:.1f}× real time)",
                f"{ref['seconds']:.1f} s (argpartition selection)", f"{ref['seconds'] / ours['seconds']:.2f}×",
                mem, f"target faster than real time; max deviation {ours['max_dev']:.2f} body lengths, "
                     f"finished {ours['finished']}; median of 3"),
            row(STAGE, "value tables (8 directions × (1+5) + free) on the same graph", f"{tables:.1f} s",
                notes="target ≤ 60 s; control.build_tables, one run", peak_mem=t_mem)]


def run(quick: bool) -> list[dict]:
    sizes = (1000, 3000) if quick else (5000, 20000)
    small, large = (library(n) for n in sizes)
    rows = []
    mouse = mouse_library()
    if mouse is not None and not quick:
        rows += _compare("mouse", mouse, None, repeat=3, ks=(None, K))
    rows += _compare("synthetic", small, str(small / "fish.pose.csv"), repeat=1)
    rows += dask_rows(small)
    big_rows, folder = _large(large, str(large / "fish.pose.csv"))
    rows += big_rows + search_rows(folder)
    return rows
