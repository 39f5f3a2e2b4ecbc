"""The batch's shared tables: each distinct row once, every item pointing at a row equal to its own."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from taichi_fibre.engine.state import _table

POOL = [0.0, -0.0, 1.0, 2.5, 1e-300, np.inf]


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.lists(st.lists(st.sampled_from(POOL), min_size=6, max_size=6), min_size=1, max_size=8),
       st.lists(st.tuples(st.integers(0, 7), st.integers(1, 5)), min_size=1, max_size=40))
def test_table_is_numpys_unique_of_the_rows(width, pool, picks):
    rows = np.array([pool[i % len(pool)][:width] for i, times in picks for _ in range(times)])
    table, index = _table(rows)
    expected, inverse = np.unique(rows, axis=0, return_inverse=True)
    assert np.array_equal(table, expected)
    assert np.array_equal(index, inverse.reshape(-1))
    assert index.dtype == np.int32 and np.array_equal(table[index], rows)


def test_an_empty_table_has_one_row_of_zeros():
    table, index = _table(np.zeros((0, 3)))
    assert table.shape == (1, 3) and not table.any() and len(index) == 0
