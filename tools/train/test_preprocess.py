"""Tests of preprocess.py: the FPS rule against tests/fixtures/preprocess.json (the file the Rust side
checks too), the unit cases of src/geometry/sampling.rs, and the 6-vector <-> 4x4 conversions."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import preprocess  # noqa: E402

FIXTURE = os.path.join(os.path.dirname(os.path.dirname(HERE)), "tests", "fixtures", "preprocess.json")


def load_fixture() -> dict:
    with open(FIXTURE, encoding="utf-8") as f:
        return json.load(f)


def test_fixture_has_the_cases_the_contract_asks_for():
    clouds = load_fixture()["clouds"]
    sizes = [(len(c["points"]), c["n"]) for c in clouds]
    assert any(n_pts > n for n_pts, n in sizes) and any(n_pts < n for n_pts, n in sizes)
    assert any(len({tuple(p) for p in c["points"]}) < len(c["points"]) for c in clouds)  # duplicates
    assert os.path.getsize(FIXTURE) < 200_000


@pytest.mark.parametrize("case", range(4))
def test_fps_and_centre_match_the_fixture(case):
    c = load_fixture()["clouds"][case]
    points = np.array(c["points"], dtype=np.float64).astype(np.float32)
    idx = preprocess.fps_indices(points, c["n"])
    assert idx.tolist() == c["fps_indices"], c["name"]
    prepared, offset = preprocess.prepare(points, c["n"])
    np.testing.assert_allclose(offset, c["centre"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(prepared, points[idx] - offset, atol=1e-6)


def test_unit_cases_of_the_rust_sampler():
    line = np.array([[i * 0.1, 0.0, 0.0] for i in range(11)], dtype=np.float32)
    assert preprocess.fps_indices(line, 3).tolist() == [0, 10, 5]
    three = np.array([[0, 0, 0], [1, 0, 0], [-1, 0, 0]], dtype=np.float32)
    assert preprocess.fps_indices(three, 5).tolist() == [0, 1, 2, 0, 1]
    assert preprocess.fps_indices(np.zeros((0, 3), np.float32), 4).size == 0


def test_fps_prefix_is_the_smaller_fps():
    pts = np.random.default_rng(1).normal(size=(700, 3)).astype(np.float32)
    assert preprocess.fps_indices(pts, 300)[:100].tolist() == preprocess.fps_indices(pts, 100).tolist()


def random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    ).transpose(2, 0, 1)


def test_vec6_round_trip_including_near_zero_and_near_pi():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(6, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    special = np.concatenate([axes * 1e-9, axes * 1e-4, axes * (np.pi - 1e-7), axes * np.pi, np.zeros((1, 3))])
    rots = np.concatenate([random_rotations(rng, 200), preprocess.axis_angle_to_matrix(special)])
    t = np.zeros((len(rots), 4, 4))
    t[:, :3, :3], t[:, :3, 3], t[:, 3, 3] = rots, rng.normal(size=(len(rots), 3)), 1.0
    v = preprocess.matrix_to_vec6(t)
    assert np.all(np.linalg.norm(v[:, 3:], axis=1) <= np.pi + 1e-9)
    np.testing.assert_allclose(preprocess.vec6_to_matrix(v), t, atol=1e-9)
    # Small angles come back as the same vector, not just the same matrix.
    np.testing.assert_allclose(
        preprocess.matrix_to_axis_angle(preprocess.axis_angle_to_matrix(special[:12])), special[:12], atol=1e-12
    )


def test_torch_rodrigues_matches_numpy():
    torch = pytest.importorskip("torch")
    r = np.random.default_rng(2).normal(size=(50, 3))
    r[:5] *= 1e-6
    got = preprocess.torch_axis_angle_to_matrix(torch.tensor(r)).numpy()
    np.testing.assert_allclose(got, preprocess.axis_angle_to_matrix(r), atol=1e-10)
