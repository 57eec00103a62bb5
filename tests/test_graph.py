import numpy as np
import pytest

from videosprites.errors import FormatError, InputError
from videosprites.graph import TransitionGraph, remove_dead_ends


def _brute_reachable_forever(cost: np.ndarray) -> np.ndarray:
    """Samples from which an infinite walk exists (plain fixed point, the oracle)."""
    ok = np.ones(cost.shape[0], dtype=bool)
    while True:
        new = ok & (np.isfinite(cost) & ok[None, :]).any(axis=1)
        if (new == ok).all():
            return ok
        ok = new


def test_from_dense_keeps_zero_costs_and_sorts():
    T = np.full((4, 4), np.inf)
    T[0, 2], T[0, 1], T[1, 0], T[2, 3] = 0.5, 0.0, 0.0, 2.0
    g = TransitionGraph.from_dense(T)
    assert g.indptr.tolist() == [0, 2, 3, 4, 4]
    assert g.indices.tolist() == [1, 2, 0, 3]
    assert g.cost.tolist() == [0.0, 0.5, 0.0, 2.0]
    assert g.indices.dtype == np.int32 and g.cost.dtype == np.float32
    idx, c = g.successors(0)
    assert idx.tolist() == [1, 2]


def test_duplicate_edges_keep_minimum():
    g = TransitionGraph.from_edges([0, 0, 0, 1], [1, 1, 1, 0], [3.0, 1.0, 2.0, 0.0], n=2)
    assert g.indices.tolist() == [1, 0] and g.cost.tolist() == [1.0, 0.0]


def test_dead_end_removal_leaves_every_sample_continuable():
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = 12
        T = np.where(rng.random((n, n)) < 0.12, rng.random((n, n)), np.inf)
        g = remove_dead_ends(TransitionGraph.from_dense(T))
        alive = g.alive
        if not alive.any():
            continue
        out_deg = np.diff(g.indptr)
        assert (out_deg[alive] > 0).all()
        assert alive[g.indices].all()  # no edge leads out of the kept set
        assert (out_deg[~alive] == 0).all()
        # every kept sample can continue forever inside the kept set
        dense = np.full((n, n), np.inf)
        rows = np.repeat(np.arange(n), out_deg)
        dense[rows, g.indices] = g.cost
        assert _brute_reachable_forever(dense)[alive].all()
        assert g.info["dead_ends_removed"] == n - alive.sum()


def test_save_load_round_trip_and_format_checks(tmp_path):
    T = np.full((3, 3), np.inf)
    T[0, 1], T[1, 2], T[2, 0] = 0.0, 0.25, 1.0
    g = TransitionGraph.from_dense(T, note="x")
    path = tmp_path / "transitions.h5"
    g.save(path, params={"k": 1}, inputs={"sprites.h5": "abc"})
    h = TransitionGraph.load(path)
    for name in ("indptr", "indices", "cost", "alive"):
        np.testing.assert_array_equal(getattr(g, name), getattr(h, name))
    assert h.info == {"note": "x"}
    import h5py
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 99
    with pytest.raises(FormatError, match="newer"):
        TransitionGraph.load(path)
    with pytest.raises(InputError, match="vsprite train"):
        TransitionGraph.load(tmp_path / "missing" / "transitions.h5")
