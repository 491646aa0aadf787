"""order_tie_runs and stable_argsort: the entries of each run of equal keys in index order (or its mirror)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from scanmesh.tie_order import order_tie_runs, stable_argsort


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(0, 4), max_size=60), st.booleans(), st.integers(0, 2**31 - 1))
def test_runs_are_sorted_by_index_like_a_lexsort(values, descending, seed):
    keys = np.array(values, dtype=np.float64)
    order = np.random.default_rng(seed).permutation(len(keys))
    order = order[np.argsort(keys[order], kind="stable")]  # sorted by key, ties shuffled
    order_tie_runs(keys, order, descending)
    index = np.arange(len(keys))
    expected = np.lexsort((-index if descending else index, keys))
    assert order.tolist() == expected.tolist()


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.one_of(st.sampled_from([0.0, -0.0, 1.0, -2.5]), st.floats(-1e3, 1e3, allow_nan=False)), max_size=60),
    st.booleans(),
)
def test_stable_argsort_is_numpys_stable_argsort(values, as_int):
    key = np.array(values, np.float64)
    if as_int:
        key = np.round(key).astype(np.int64)
    assert np.array_equal(stable_argsort(key), np.argsort(key, kind="stable"))
