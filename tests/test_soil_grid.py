"""The cell-list pair search against the all-pairs reference."""

from __future__ import annotations

import numpy as np
import pytest

from soil.grid import all_pairs_reference, neighbour_pairs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cell_list_equals_all_pairs(seed):
    rng = np.random.default_rng(seed)
    n = 400
    pos = rng.uniform([0.0, -0.2], [0.6, 0.05], (n, 2))
    pos[:10] += rng.uniform(-1.0, 1.0, (10, 2))  # outliers far outside the grid (clamped)
    rad = rng.uniform(0.006, 0.01, n)
    skin = 0.004
    got = neighbour_pairs(pos, rad, skin)
    ref = all_pairs_reference(pos, rad, skin)
    assert len(ref) > n  # the configuration is dense enough to matter
    np.testing.assert_array_equal(got, ref)  # same pairs, same lexicographic order


def test_neighbour_pairs_rejects_bad_radius():
    with pytest.raises(ValueError, match="radii_m"):
        neighbour_pairs(np.zeros((2, 2)), np.array([0.01, 0.0]), 0.001)
