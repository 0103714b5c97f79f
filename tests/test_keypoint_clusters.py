"""``keypoints.cluster_points`` on condensed distances gives the labels of the dense formula
(``|x_i - x_j| + w (1 - n_i . n_j)`` on the full matrix), on seeded random surfaces."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from forcegrasp.model.keypoints import cluster_points


def _dense_reference(points: np.ndarray, normals: np.ndarray, t: float, w: float) -> np.ndarray:
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    d = d + w * (1.0 - np.clip(normals @ normals.T, -1.0, 1.0))
    np.fill_diagonal(d, 0.0)
    z = linkage(squareform(0.5 * (d + d.T), checks=False), method="average")
    raw = fcluster(z, t=t, criterion="distance")
    _, first, inv = np.unique(raw, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv]


@pytest.mark.parametrize("k", [2, 7, 60, 400])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_condensed_clusters_equal_the_dense_formula(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(k, 3))
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    x = 0.05 * n + 0.01 * rng.normal(size=(k, 3))  # a noisy sphere: several clusters
    for t, w in ((0.08, 0.1), (0.03, 0.1), (0.08, 1.0)):
        got = cluster_points(x, n, t, w)
        np.testing.assert_array_equal(got, _dense_reference(x, n, t, w))


def test_a_slim_objects_two_sides_stay_apart() -> None:
    """Two faces 4 mm apart with opposite normals: the normal term splits them."""
    g = np.stack(np.meshgrid(np.linspace(0, 0.02, 5), np.linspace(0, 0.02, 5)), -1).reshape(-1, 2)
    top = np.c_[g, np.full(len(g), 0.002)]
    bottom = np.c_[g, np.full(len(g), -0.002)]
    x = np.r_[top, bottom]
    n = np.r_[np.tile([0, 0, 1.0], (len(g), 1)), np.tile([0, 0, -1.0], (len(g), 1))]
    labels = cluster_points(x, n, 0.08, 0.1)
    assert len(set(labels[: len(g)])) == 1 and len(set(labels[len(g) :])) == 1
    assert labels[0] != labels[-1]
