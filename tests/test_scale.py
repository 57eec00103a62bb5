"""Candidate pruning (prune.py), candidate features and sparse T (sparse.py),
resumable blocks and Dask (issue 6): kernels against numpy oracles, the pruned
graph against the dense oracle on a synthetic clip, resume, Dask = local."""
from __future__ import annotations

import shutil
import socket
import time

import h5py
import numpy as np
import pytest

from videosprites.similarity import candidate_graph, prune, candidates as sparse
from videosprites.project import learn
from videosprites.errors import InputError
from videosprites.similarity.features import pair_features, prepare_side
from videosprites.similarity.l2 import l2_distance


def _stack(rng, n=12, side=8):
    stack = rng.integers(0, 256, (n, side, side, 4), dtype=np.uint8)
    stack[..., 3][rng.random((n, side, side)) < 0.3] = 0
    return stack


def test_blocked_nearest_equals_brute_force():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(37, 5)).astype(np.float32), rng.normal(size=(29, 5)).astype(np.float32)
    exclude = rng.integers(-1, 29, 37)
    got = prune.nearest(a, b, 6, exclude=exclude, block=8)
    assert np.array_equal(got, prune.nearest_numpy(a, b, 6, exclude=exclude))
    assert not (got == exclude[:, None]).any()


def test_thumbnails_equal_numpy_block_means():
    stack = _stack(np.random.default_rng(4), n=5, side=12)
    np.testing.assert_allclose(prune.thumbnails(stack, side=4), prune.thumbnails_numpy(stack, side=4),
                               rtol=1e-6, atol=1e-7)
    assert prune.thumbnails(stack, side=5).shape == (5, 6 * 6 * 4)   # block 2, canvas cut to 12


def test_pair_l2_equals_numpy_and_dense_baseline():
    rng = np.random.default_rng(1)
    stack = _stack(rng)
    i, j = rng.integers(0, 12, 40), rng.integers(0, 12, 40)
    got = prune.pair_l2(stack, i, j)
    np.testing.assert_allclose(got, prune.pair_l2_numpy(stack, i, j), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(got, l2_distance(stack)[i, j], rtol=1e-3, atol=1e-3)


def test_transition_pair_features_equal_dense_features():
    rng = np.random.default_rng(2)
    stack, v, area = _stack(rng, n=20), rng.normal(size=(20, 2)), rng.random(20) * 50
    i, j = rng.integers(0, 19, 60), rng.integers(1, 20, 60)
    dense = pair_features(stack, v, area)
    got = sparse.transition_pair_features(prepare_side(stack, v, area), i, j)
    np.testing.assert_allclose(got[0], dense[:, i, j - 1], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(got[1], dense[:, i + 1, j], rtol=1e-5, atol=1e-5)


def test_descriptor_candidates_skip_the_natural_successor():
    rng = np.random.default_rng(3)
    desc = rng.normal(size=(50, 4)).astype(np.float32)
    has_next = np.ones(50, bool)
    has_next[[9, 30, 49]] = False
    indptr, indices = prune.candidate_transitions(desc, has_next, 7)
    rows = np.repeat(np.arange(50), np.diff(indptr))
    assert set(np.unique(rows)) == set(np.flatnonzero(has_next[:-1]))
    assert np.all(indices != rows + 1) and np.all(has_next[indices - 1])


# ---------------------------------------------------------------- a synthetic clip, dense vs pruned

CLIP_K = 100  # candidates per sample of the clip below


@pytest.fixture(scope="module")
def clip(tmp_path_factory, synthetic_fish):
    """A 500-frame synthetic fish with dense features, candidate features (K = 100)
    and truth labels. (K = 60 kept 97.4 % of the dense best-50 transitions once
    the matte kept faint soft edges (issue 13), K = 80 keeps 99.1 %; once the
    pixel features compare heading-aligned images (issue 12) K = 80 keeps
    98.7 %, K = 100 passes the 99 % bound.)"""
    from videosprites.similarity.features import compute_features
    from videosprites.project.learn import label_folder

    from conftest import project_copy

    folder = project_copy(synthetic_fish(500, (160, 120), seed=3), tmp_path_factory.mktemp("clip") / "p")
    csv = folder / "fish.pose.csv"
    compute_features(folder)
    sparse.compute_candidates(folder, k=CLIP_K, block=128)
    label_folder(folder, truth=csv, n_pairs=2000, seed=0)
    return folder


def _fit(folder):
    from videosprites.similarity.labels import LabelStore
    from videosprites.library import SpriteLibrary
    from videosprites.similarity.metric import fit_operating, usable_labels
    from videosprites.similarity.source import DenseSource

    lib = SpriteLibrary.load(folder / "sprites.h5", stack=False)
    i, j, y = usable_labels(lib, LabelStore(folder / "labels.jsonl", n=lib.n).read())
    dense = DenseSource.load(folder, lib)
    return lib, dense, fit_operating(dense.transition_features(i, j), y), (i, j)


def test_pruned_graph_keeps_the_dense_best_transitions(clip):
    lib, dense, clf, (i, j) = _fit(clip)
    pruned = candidate_graph.SparseSource(clip, lib)
    np.testing.assert_allclose(pruned.transition_features(i, j), dense.transition_features(i, j),
                               rtol=1e-5, atol=1e-4)   # looked up or computed on demand
    np.testing.assert_allclose(pruned.l2_transition(i, j), dense.l2_transition(i, j), rtol=2e-3, atol=1e-3)
    g_dense, _ = dense.graph(clf, None)
    g_pruned, _ = pruned.graph(clf, None)
    assert g_dense.n_edges > 5 * lib.n
    assert candidate_graph.agreement(g_dense, g_pruned, best=50) >= 0.99
    # every pruned transition is a dense one, at the same cost
    a, b = g_dense.to_csr(), g_pruned.to_csr()
    r, c = b.nonzero()
    np.testing.assert_allclose(np.asarray(a[r, c]).ravel(), b.data[b.data > 0], rtol=1e-4, atol=1e-4)


class Interrupter:
    """Wraps ``module.name`` (a per-block function): the call after ``stop_after``
    calls raises KeyboardInterrupt (None: never); ``calls`` counts those that ran."""

    def __init__(self, monkeypatch, module, name: str):
        self.calls, self.stop_after, real = 0, None, getattr(module, name)

        def wrapped(*args, **kwargs):
            if self.calls == self.stop_after:
                raise KeyboardInterrupt
            self.calls += 1
            return real(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapped)

    def run(self, stop_after: int | None, fn, *args, **kwargs):
        self.calls, self.stop_after = 0, stop_after
        if stop_after is None:
            return fn(*args, **kwargs)
        with pytest.raises(KeyboardInterrupt):
            fn(*args, **kwargs)


def test_resume_after_an_interruption_equals_an_uninterrupted_run(clip, tmp_path, monkeypatch):
    shutil.copy(clip / "sprites.h5", tmp_path / "sprites.h5")
    blocks = Interrupter(monkeypatch, sparse, "block_features")
    blocks.run(2, sparse.compute_candidates, tmp_path, k=CLIP_K, block=128)
    assert not (tmp_path / "candidates.h5").exists()
    with h5py.File(tmp_path / "candidates.h5.partial") as f:
        done = f["done"][()]
    assert done.sum() == 2 and done.size > 2
    blocks.run(None, sparse.compute_candidates, tmp_path, k=CLIP_K, block=128)
    assert blocks.calls == done.size - 2       # finished blocks are not recomputed
    ref, got = sparse.load_candidates(clip), sparse.load_candidates(tmp_path)
    for a, b in zip(ref, got):
        assert np.array_equal(a, b)


def test_dask_local_cluster_equals_the_local_run(clip, tmp_path):
    pytest.importorskip("distributed")
    shutil.copy(clip / "sprites.h5", tmp_path / "sprites.h5")
    sparse.compute_candidates(tmp_path, k=CLIP_K, block=128, dask="local:2")
    ref, got = sparse.load_candidates(clip), sparse.load_candidates(tmp_path)
    assert np.array_equal(ref.indices, got.indices)
    np.testing.assert_allclose(got.features, ref.features, rtol=1e-6, atol=0)


def _die_once(marker: str, x: int) -> int:
    """A block task whose first run kills its worker process (a crash, not an exception)."""
    import os

    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return 2 * x


def _always_die(x: int) -> int:
    import os

    os._exit(1)


def test_a_block_on_a_dying_worker_is_recomputed_and_endless_deaths_stop_cleanly(tmp_path):
    """Issue 6, bad input: a worker that dies mid-run → its block is run again
    elsewhere; workers that keep dying → a one-line InputError that says to
    rerun (the caller has written the blocks that finished, see the resume test)."""
    import sys

    distributed = pytest.importorskip("distributed")
    import cloudpickle
    import dask

    from videosprites.similarity.dask_blocks import run_blocks

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import tests/
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                     dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = dict(run_blocks(client, _die_once, [(k, (str(tmp_path / "died"), k)) for k in range(6)]))
        assert got == {k: 2 * k for k in range(6)} and (tmp_path / "died").exists()
        done = []
        with pytest.raises(InputError, match="kept dying.*rerun the same command"):
            for key, value in run_blocks(client, _always_die, [(0, (1,))]):
                done.append(key)
        assert done == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_one_line_error_and_writes_nothing(clip, tmp_path, cli):
    from conftest import assert_clean_error

    pytest.importorskip("distributed")
    shutil.copy(clip / "sprites.h5", tmp_path / "sprites.h5")
    t0 = time.perf_counter()
    proc = cli("features", tmp_path, "--dask", f"tcp://127.0.0.1:{_free_port()}", "-q")
    assert time.perf_counter() - t0 < 10
    assert_clean_error(proc, "cannot reach the Dask scheduler")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sprites.h5"]


def test_missing_dask_gives_the_install_hint(monkeypatch):
    import sys

    from videosprites.similarity import dask_blocks as _dask

    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(InputError, match=r"pip install videosprites\[dask\]"):
        with _dask.connect("local:2"):
            pass


def test_cli_candidates_then_estimate_labels_then_train(clip, tmp_path, cli):
    from conftest import assert_clean_error

    shutil.copy(clip / "sprites.h5", tmp_path / "sprites.h5")
    assert_clean_error(cli("features", tmp_path, "--dense", "--dask", "local:2", "-q"), "--dense")
    assert_clean_error(cli("features", tmp_path, "--candidates", "0", "-q"), "--candidates", "1..")
    assert cli("features", tmp_path, "--candidates", "40", "-q").returncode == 0
    assert not (tmp_path / "features.h5").exists()
    assert cli("label", tmp_path, "--estimate", "--pairs", "600", "-q").returncode == 0
    proc = cli("train", tmp_path)
    assert proc.returncode == 0, proc.stderr
    from videosprites.similarity.graph import TransitionGraph

    graph = TransitionGraph.load(tmp_path / "transitions.h5")
    assert graph.info["candidates"] > 0 and graph.alive.sum() > 0.5 * graph.n
    assert not (tmp_path / "transitions.h5.partial").exists()      # removed once T is saved


def test_sparse_t_in_row_blocks_resumes_and_equals_one_block(clip, tmp_path, monkeypatch):
    lib, _, clf, _ = _fit(clip)
    partial, blocks = tmp_path / "transitions.h5.partial", Interrupter(monkeypatch, candidate_graph, "_block_edges")
    with sparse.open_candidates(clip) as f:
        whole, acc = candidate_graph.transition_graph(f, lib.has_next(), clf, block=10 ** 6)   # in memory
        blocks.run(3, candidate_graph.transition_graph, f, lib.has_next(), clf, block=64, partial=partial)
        with h5py.File(partial) as p:
            assert p["done"][()].sum() == 3 and p["rows"].shape[0] == p["ends"][2]
        blocked, acc_b = blocks.run(None, candidate_graph.transition_graph, f, lib.has_next(), clf, block=64,
                                    partial=partial)
    assert blocks.calls == -(-lib.n // 64) - 3           # finished blocks are not recomputed
    for name in ("indptr", "indices", "cost", "alive"):
        assert np.array_equal(getattr(whole, name), getattr(blocked, name))
    assert acc == pytest.approx(acc_b)


def test_features_stage_takes_the_candidate_path_above_the_threshold(clip, tmp_path, monkeypatch):
    shutil.copy(clip / "sprites.h5", tmp_path / "sprites.h5")
    assert not learn.use_sparse(sparse.SPARSE_ABOVE) and learn.use_sparse(sparse.SPARSE_ABOVE + 1)
    assert not learn.use_sparse(10 ** 6, dense=True) and learn.use_sparse(10, candidates=5)
    monkeypatch.setattr(sparse, "SPARSE_ABOVE", 100)
    assert [sparse.default_k(n) for n in (100, 2314, 20_000)] == [sparse.MIN_K, 144, sparse.DEFAULT_K]
    monkeypatch.setattr(sparse, "MIN_K", 20)
    monkeypatch.setattr(sparse, "K_SHARE", 10 ** 6)
    assert learn.features_stage(tmp_path).name == "candidates.h5"
    cand = sparse.load_candidates(tmp_path)
    assert set(np.diff(cand.indptr)) == {0, 20}          # K per sample with a successor
