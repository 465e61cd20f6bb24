"""Tests of losses.py: Eq. 1 (zero for identical sets, symmetric, positive otherwise, the moment formula
equals the point-wise definition), the variance loss, the classifier loss parts and the AUC."""

from __future__ import annotations

import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import losses as L  # noqa: E402
import preprocess  # noqa: E402


def random_poses(rng, n):
    v = np.concatenate([rng.normal(scale=0.05, size=(n, 3)), rng.normal(size=(n, 3))], axis=1)
    return v, preprocess.vec6_to_matrix(v)


def setup(seed=0, r=5, m=4):
    rng = np.random.default_rng(seed)
    pts = torch.tensor(rng.normal(scale=[0.05, 0.02, 0.01], size=(1, 300, 3)))
    pred6, pred_m = random_poses(rng, r)
    _, gt = random_poses(rng, m)
    return pts, torch.tensor(pred6)[None], torch.tensor(pred_m)[None], torch.tensor(gt)[None]


def test_cost_matrix_equals_the_pointwise_definition():
    pts, pred6, pred_m, gt = setup()
    mean, second = L.point_moments(pts)
    cost = L.pose_costs(pred6, gt, mean, second)[0].numpy()
    p = pts[0].numpy()
    for i in range(pred_m.shape[1]):
        for j in range(gt.shape[1]):
            a = p @ pred_m[0, i, :3, :3].numpy().T + pred_m[0, i, :3, 3].numpy()
            b = p @ gt[0, j, :3, :3].numpy().T + gt[0, j, :3, 3].numpy()
            assert abs(cost[i, j] - ((a - b) ** 2).sum(1).mean()) < 1e-9


def test_proposal_loss_is_zero_for_identical_sets_symmetric_and_positive_otherwise():
    pts, pred6, pred_m, gt = setup(r=4, m=4)
    mean, second = L.point_moments(pts)
    full = torch.ones(1, 4, dtype=torch.bool)
    same, _ = L.proposal_loss(pred6, pred_m, full, mean, second)
    assert float(same) < 1e-12
    # A permuted copy of the set is the same set.
    same_perm, _ = L.proposal_loss(pred6[:, [2, 0, 3, 1]], pred_m, full, mean, second)
    assert float(same_perm) < 1e-12
    gt6 = torch.tensor(preprocess.matrix_to_vec6(gt[0].numpy()))[None]
    ab, _ = L.proposal_loss(pred6, gt, full, mean, second)
    ba, _ = L.proposal_loss(gt6, pred_m, full, mean, second)
    assert float(ab) > 1e-4 and abs(float(ab) - float(ba)) < 1e-9


def test_padded_targets_are_ignored():
    pts, pred6, _, gt = setup(r=5, m=4)
    mean, second = L.point_moments(pts)
    padded = torch.cat([gt, torch.eye(4, dtype=gt.dtype).expand(1, 3, 4, 4)], dim=1)
    mask = torch.tensor([[True] * 4 + [False] * 3])
    a, _ = L.proposal_loss(pred6, gt, torch.ones(1, 4, dtype=torch.bool), mean, second)
    b, _ = L.proposal_loss(pred6, padded, mask, mean, second)
    assert abs(float(a) - float(b)) < 1e-12


def test_variance_loss():
    assign = torch.tensor([[0, 0, 1, 1, -1], [0, 0, 1, -1, -1]])
    has = torch.tensor([True, True])
    coincide = torch.tensor([[[1.0, 2, 3], [1, 2, 3], [0, 0, 1], [0, 0, 1], [9, 9, 9]]] * 2)
    assert float(L.variance_loss(coincide, assign, has)) == 0.0
    spread = coincide.clone()
    spread[0, 1] = torch.tensor([1.0, 2, 5])  # group 0 of sample 0: points 2 apart -> variance 1
    assert abs(float(L.variance_loss(spread, assign, has)) - 0.5) < 1e-6  # (1 + 0) / 2 samples
    assert abs(float(L.variance_loss(spread, assign, torch.tensor([False, True])))) < 1e-9


def test_classifier_loss_parts():
    torch.manual_seed(0)
    b, n = 3, 2048
    out = {"stable_logit": torch.randn(b), "contact_logit": torch.randn(b, n), "offset": torch.randn(b, n, 3) * 0.1}
    batch = {
        "stable": torch.tensor([1.0, 0.0, 1.0]),
        "has_contacts": torch.tensor([False, False, False]),
        "contact_label": torch.zeros(b, n),
        "offset": torch.zeros(b, n, 3),
        "offset_mask": torch.zeros(b, n, dtype=torch.bool),
        "assign": torch.full((b, n), -1),
        "points": torch.randn(b, n, 4) * 0.05,
    }
    loss, parts = L.classifier_loss(out, batch)
    assert parts["contact"] == parts["offset"] == parts["variance"] == 0.0
    assert abs(float(loss) - parts["stable"]) < 1e-6
    batch["has_contacts"] = torch.tensor([True, False, False])
    batch["offset_mask"][0, :100] = True
    batch["assign"][0, :100] = torch.arange(100) % 7
    loss, parts = L.classifier_loss(out, batch)
    assert parts["contact"] > 0 and parts["offset"] > 0 and parts["variance"] > 0
    expected = parts["stable"] + parts["contact"] + 10 * parts["offset"] + 2 * parts["variance"]
    assert abs(float(loss) - expected) < 1e-4


def test_auc():
    labels = np.array([0, 0, 1, 1, 0, 1])
    scores = np.array([0.1, 0.4, 0.35, 0.8, 0.4, 0.4])
    pairs = [(s1 > s0) + 0.5 * (s1 == s0) for s1 in scores[labels == 1] for s0 in scores[labels == 0]]
    assert abs(L.roc_auc(labels, scores) - np.mean(pairs)) < 1e-12
    assert L.roc_auc([0, 1], [0.2, 0.9]) == 1.0 and L.roc_auc([0, 1], [0.9, 0.2]) == 0.0
    m = L.classifier_metrics(np.array([1, 1, 0, 0]), np.array([3.0, -1.0, 2.0, -3.0]))
    assert m["accuracy"] == 0.5 and m["precision_at_0.8"] == 0.5 and m["accepted_at_0.8"] == 0.5
