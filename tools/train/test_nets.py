"""Tests of the classifier v2 kNN rule (`nets.exact_knn`, `nets.classifier_neighbours`): the contract's
order by (f32 squared distance, index) with ties to the lower index, on a hand-made cloud with
duplicate points; the fast "select" method equals the stable-sort definition on tie-heavy clouds; the
centroid layout (SA1 rows 0..64 + 1024..1088, SA2 = SA1 centroids 0..16 + 64..80)."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import nets  # noqa: E402


def brute_force(centroids: np.ndarray, points: np.ndarray, k: int) -> np.ndarray:
    """The rule written out in plain Python: f32 ((dx*dx + dy*dy) + dz*dz), sorted by (distance, index)."""
    out = []
    for c in centroids.astype(np.float32):
        d = []
        for i, p in enumerate(points.astype(np.float32)):
            dx, dy, dz = p[0] - c[0], p[1] - c[1], p[2] - c[2]
            d.append((np.float32(np.float32(dx * dx) + np.float32(dy * dy)) + np.float32(dz * dz), i))
        out.append([i for _, i in sorted(d)[:k]])
    return np.array(out)


@pytest.mark.parametrize("method", ["sort", "select"])
def test_tie_rule_on_hand_made_cloud_with_duplicates(method):
    # Index: 0 origin, 1 and 2 duplicates at x = 1, 3 a duplicate of the origin, 4 at y = -1 (the same
    # distance from the origin as 1 and 2), 5 far, 6 a third copy of x = 1, 7 at z = 1 (tie with 1, 2, 4, 6).
    pts = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0], [0, -1, 0], [5, 5, 5], [1, 0, 0], [0, 0, 1]], np.float32
    )
    cents = pts[[0, 1, 5]]
    got = nets.exact_knn(torch.from_numpy(cents)[None], torch.from_numpy(pts)[None], 4, method)[0].numpy()
    # From the origin: 0 and 3 at 0, then the distance-1 ties 1, 2, 4, 6, 7 by index -> 1, 2.
    assert got[0].tolist() == [0, 3, 1, 2]
    # From x = 1: its three copies 1, 2, 6 (distance 0, by index), then 0 and 3 (distance 1) -> 0.
    assert got[1].tolist() == [1, 2, 6, 0]
    # From (5, 5, 5): itself, then 1, 2, 6 and 7 all at 66 -> the lowest indices 1, 2, 6.
    assert got[2].tolist() == [5, 1, 2, 6]
    assert got.tolist() == brute_force(cents, pts, 4).tolist()
    assert got.dtype == np.int64


def test_select_method_equals_the_stable_sort_definition_with_many_ties():
    rng = np.random.default_rng(3)
    for grid in (None, 0.01, 0.04):
        pts = rng.normal(scale=0.05, size=(3, 300, 3))
        if grid:
            pts = np.round(pts / grid) * grid  # many exact equal distances
        pts = torch.from_numpy(pts.astype(np.float32))
        cents = pts[:, :40]
        a = nets.exact_knn(cents, pts, 16, "sort")
        b = nets.exact_knn(cents, pts, 16, "select")
        assert torch.equal(a, b)
    assert a[0].tolist() == brute_force(cents[0].numpy(), pts[0].numpy(), 16).tolist()


def test_classifier_neighbours_layout_and_rule():
    rng = np.random.default_rng(4)
    pts = np.zeros((2, 2048, 4), np.float32)
    pts[:, :, :3] = np.round(rng.normal(scale=0.05, size=(2, 2048, 3)) / 0.02) * 0.02  # duplicates
    pts[:, :1024, 3] = 1.0
    nb1, nb2 = nets.classifier_neighbours(torch.from_numpy(pts))
    assert nb1.shape == (2, 128, 16) and nb2.shape == (2, 32, 16) and nb1.dtype == torch.int64
    xyz = pts[1, :, :3]
    c1 = np.concatenate([xyz[0:64], xyz[1024:1088]])
    c2 = np.concatenate([c1[0:16], c1[64:80]])
    for i in (0, 63, 64, 127):
        assert nb1[1, i].tolist() == brute_force(c1[i : i + 1], xyz, 16)[0].tolist()
    for j in (0, 15, 16, 31):
        assert nb2[1, j].tolist() == brute_force(c2[j : j + 1], c1, 16)[0].tolist()
    # Every centroid is among its own neighbours (distance 0), unless 16 lower-index duplicates precede it.
    rows = np.r_[0:64, 1024:1088]
    assert all(rows[i] in nb1[1, i].tolist() for i in range(128) if (xyz[: rows[i]] == xyz[rows[i]]).all(1).sum() < 16)
