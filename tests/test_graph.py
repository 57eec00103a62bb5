import numpy as np
import pytest

from videosprites.errors import FormatError, InputError
from videosprites.similarity.graph import TransitionGraph, remove_dead_ends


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


# ---------------------------------------------------------------- the graph synthesis runs on

def _edges(g):
    rows = np.repeat(np.arange(g.n), np.diff(g.indptr))
    return dict(zip(zip(rows.tolist(), g.indices.tolist()), g.cost.tolist()))


def test_synthesis_graph_drops_the_band_and_charges_jumps():
    from videosprites.similarity.graph import synthesis_graph

    # two runs 0…5 and 6…9; every transition offered at cost 1 + |j − (i+1)|/10, natural ones 0
    n = 10
    has_next = np.array([True] * 5 + [False] + [True] * 3 + [False])
    T = np.array([[1 + abs(j - i - 1) / 10 for j in range(n)] for i in range(n)])
    T[np.arange(n - 1)[has_next[:-1]], np.arange(1, n)[has_next[:-1]]] = 0.0
    g = synthesis_graph(TransitionGraph.from_dense(T), has_next, band=2, jump_cost=3.0)
    e = _edges(g)
    tau = float(np.median(T[T > 0]))
    assert g.info["tau"] == pytest.approx(tau) and g.tau == pytest.approx(tau)
    assert all((i, i) not in e for i in range(n))
    assert (2, 3) in e and e[(2, 3)] == 0.0                      # natural successor kept, free
    assert not {(2, 1), (2, 4), (2, 5)} & e.keys() and (2, 0) in e  # the band: |j − 3| ≤ 2 in run 0
    assert e[(2, 6)] == pytest.approx(1.3 + 3 * tau, rel=1e-6)    # another run: a jump, charged
    assert (5, 9) in e and (5, 4) not in e and (5, 3) in e        # run end: |j − 6| ≤ 2 within run 0
    assert g.info["band"] == 2 and g.info["jump_cost"] == pytest.approx(3 * tau)


def test_synthesis_graph_rejects_bad_parameters():
    from videosprites.errors import ParameterError
    from videosprites.similarity.graph import synthesis_graph

    g = TransitionGraph.from_dense(np.zeros((3, 3)))
    for bad in ({"band": -1}, {"band": 1.5}, {"jump_cost": np.nan}, {"jump_cost": -1.0}):
        with pytest.raises(ParameterError, match="band|jump_cost"):
            synthesis_graph(g, np.ones(3, bool), **bad)
