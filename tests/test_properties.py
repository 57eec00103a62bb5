"""Property tests (hypothesis): the numba kernels against their plain-numpy
oracles on random small inputs, and the invariants of the transition graph and
of value iteration checked against brute force on tiny random graphs."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from videosprites.similarity import kernels as _kernels, features, pair_kernels as _pair_kernels
from videosprites.motion.bellman import value_iteration
from videosprites.similarity.features import pair_features
from videosprites.similarity.graph import TransitionGraph, remove_dead_ends

from test_control import _brute_force_values
from test_features import max_rel_err, oracle

# deadline=None: the first example of a run may load (or compile) the kernels.
PROPERTY = settings(max_examples=40, deadline=None)


# ---------------------------------------------------------------- strategies

@st.composite
def sprite_stacks(draw):
    """(stack, velocity, area): an (N, S, S, 4) uint8 RGBA stack with a drawn
    share of transparent pixels (all, none or some), velocities some of which are
    below the speed floor, and areas."""
    n, size = draw(st.integers(1, 40)), draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    stack = rng.integers(0, 256, (n, size, size, 4), dtype=np.uint8)
    stack[..., 3][rng.random((n, size, size)) < draw(st.sampled_from([0.0, 0.3, 0.9, 1.0]))] = 0
    velocity = rng.normal(size=(n, 2)) * draw(st.sampled_from([0.01, 1.0, 5.0]))
    return stack, velocity, rng.random(n) * 500


@st.composite
def graphs(draw, *, max_n: int = 7, every_row: bool = False):
    """A random TransitionGraph on up to ``max_n`` samples, built from an edge list
    with duplicates (``from_edges`` keeps the cheapest); with ``every_row`` each
    sample has at least one successor."""
    n = draw(st.integers(1, max_n))
    edge = st.tuples(st.integers(0, n - 1), st.integers(0, n - 1),
                     st.floats(0, 10, allow_nan=False, width=32))
    edges = draw(st.lists(edge, max_size=4 * n))
    if every_row:
        edges += [(i, draw(st.integers(0, n - 1)), draw(st.floats(0, 10, width=32))) for i in range(n)]
    rows, cols, cost = (np.array(c) for c in zip(*edges)) if edges else (np.zeros(0, int),) * 3
    return TransitionGraph.from_edges(rows, cols, cost, n=n), edges


def csr_is_valid(g: TransitionGraph) -> None:
    """indptr from 0 to E, non-decreasing; each row's successors strictly increasing in [0, N)."""
    assert g.indptr.dtype == np.int64 and g.indices.dtype == np.int32 and g.cost.dtype == np.float32
    assert g.indptr[0] == 0 and g.indptr[-1] == g.n_edges and np.all(np.diff(g.indptr) >= 0)
    assert np.all((g.indices >= 0) & (g.indices < g.n)) and np.all(g.cost >= 0)
    for i in range(g.n):
        assert np.all(np.diff(g.successors(i)[0]) > 0)


def reachability(adj: np.ndarray) -> np.ndarray:
    """(N, N) bool: j reachable from i by one or more edges (transitive closure)."""
    reach = adj.copy()
    for k in range(adj.shape[0]):
        reach |= reach[:, k:k + 1] & reach[k:k + 1, :]
    return reach


# ---------------------------------------------------------------- kernels

@PROPERTY
@given(sprite_stacks())
def test_pair_features_kernel_equals_the_numpy_oracle(case):
    stack, velocity, area = case
    got = pair_features(stack, velocity, area)
    ref = oracle(stack, velocity, area)
    assert got.shape == ref.shape == (6, len(area), len(area))
    for k in range(6):
        assert max_rel_err(got[k], ref[k]) <= 1e-5, features.FEATURE_NAMES[k]


@PROPERTY
@given(sprite_stacks(), st.integers(1, 9), st.integers(0, 2**32 - 1))
def test_pixel_kernel_with_any_tile_and_listed_pairs_equals_the_oracle(case, tile, seed):
    """The dense tiled kernel (any tile side, gathered or in place) and the
    per-pair kernel give the numpy oracle's pixel terms."""
    stack, velocity, area = case
    x = features.planes(stack)
    ref = _kernels.pixel_terms_numpy(x, x)
    dense = _kernels.pixel_terms(x, x, upper=True, tile=tile)
    assert max_rel_err(dense, ref) <= 1e-5
    rng = np.random.default_rng(seed)
    a, b = rng.integers(0, len(area), 50), rng.integers(0, len(area), 50)
    planes, mean = _pair_kernels.prepare_stack(stack)
    pairs = _pair_kernels.pair_terms(planes, (velocity, mean, area), a, b, min_speed=features.MIN_SPEED,
                                neutral=features.NEUTRAL_ANGLE)
    assert max_rel_err(pairs[2:4], ref[:, a, b]) <= 1e-5


# ---------------------------------------------------------------- graph invariants

@PROPERTY
@given(graphs())
def test_from_edges_is_valid_csr_keeping_the_cheapest_duplicate(case):
    g, edges = case
    csr_is_valid(g)
    cheapest: dict[tuple[int, int], float] = {}
    for i, j, c in edges:
        cheapest[i, j] = min(c, cheapest.get((i, j), np.inf))
    got = {(i, int(j)): float(c) for i in range(g.n) for j, c in zip(*g.successors(i))}
    assert got.keys() == cheapest.keys()
    assert all(got[k] == np.float32(v) for k, v in cheapest.items())


@PROPERTY
@given(graphs())
def test_dead_end_removal_keeps_the_largest_cycle_closed_component(case):
    """After removal every kept sample has a successor, edges stay among kept
    samples, the kept set is strongly connected, no edge between kept samples is
    lost, and no larger strongly connected set with an internal edge exists
    (brute force by transitive closure)."""
    g, _ = case
    out = remove_dead_ends(g)
    csr_is_valid(out)
    adj = np.zeros((g.n, g.n), bool)              # zero-cost edges are edges too
    adj[np.repeat(np.arange(g.n), np.diff(g.indptr)), g.indices] = True
    reach = reachability(adj)
    mutual = reach & reach.T                      # i, j in one cycle-closed component
    best = max((int(mutual[i].sum()) for i in range(g.n) if mutual[i, i]), default=0)
    keep = out.alive
    assert keep.sum() == best and out.info["dead_ends_removed"] == g.n - best
    out_rows = np.repeat(np.arange(out.n), np.diff(out.indptr))
    assert np.all(keep[out_rows]) and np.all(keep[out.indices])
    assert np.all(np.diff(out.indptr)[keep] > 0)  # no dead end left
    k = np.flatnonzero(keep)
    assert np.all(mutual[np.ix_(k, k)])
    assert out.n_edges == int(adj[np.ix_(k, k)].sum())


# ---------------------------------------------------------------- value iteration

@PROPERTY
@given(graphs(max_n=5, every_row=True), st.floats(0.1, 0.95), st.integers(0, 2**32 - 1))
def test_value_iteration_reaches_the_brute_force_optimum_and_its_fixed_point(case, alpha, seed):
    g, _ = case
    bias = np.random.default_rng(seed).random(g.n) * 3
    v, sweeps, change = value_iteration(g, bias, alpha=alpha, tol=1e-13)
    assert change < 1e-13 and sweeps < 10_000
    np.testing.assert_allclose(v, _brute_force_values(g, bias, alpha), rtol=1e-9, atol=1e-9)
    # eq. (2) holds at the fixed point: V(j) = min_k T_jk + bias(k) + α V(k)
    backup = [min(float(t) + bias[k] + alpha * v[k] for k, t in zip(*g.successors(j)))
              for j in range(g.n)]
    np.testing.assert_allclose(v, backup, rtol=1e-9, atol=1e-9)
