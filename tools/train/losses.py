"""Training losses of the placement networks (placement contract, "Losses"; paper Eq. 1-3).

Owns: the proposal loss (Eq. 1, two-way min-of-N over mean squared object-point distances), the
classifier's multi-task loss (stable BCE, per-point contact BCE, smooth-L1 offsets, variance loss;
weights 1 / 1 / 10 / 2) and the validation metrics (AUC). Must not touch: networks, data, files.

Offsets are learnt in units of OFFSET_SCALE (3 cm, the radius within which points get an offset
target), so the regression targets are O(1); the variance loss uses end-points in the same units.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from preprocess import torch_axis_angle_to_matrix

OFFSET_SCALE = 0.03
WEIGHTS = {"stable": 1.0, "contact": 1.0, "offset": 10.0, "variance": 2.0}


def point_moments(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean [B, 3] and second moment E[p p^T] [B, 3, 3] of clouds [B, P, 3]."""
    mean = points.mean(1)
    second = points.transpose(1, 2) @ points / points.shape[1]
    return mean, second


def pose_costs(pred: torch.Tensor, target: torch.Tensor, mean: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """cost[b, i, j] = mean over the object points p of |T_i p - T*_j p|^2, computed from the points'
    moments: with A = R_i - R*_j and d = t_i - t*_j, cost = tr(A S A^T) + 2 d.(A mu) + |d|^2.
    pred: 6-vectors [B, r, 6]; target: 4x4 [B, M, 4, 4]; mean [B, 3]; second [B, 3, 3]."""
    rot = torch_axis_angle_to_matrix(pred[..., 3:])
    a = rot.unsqueeze(2) - target[:, None, :, :3, :3]  # [B, r, M, 3, 3]
    d = pred[..., None, :3] - target[:, None, :, :3, 3]  # [B, r, M, 3]
    a_s = a @ second[:, None, None]  # [B, r, M, 3, 3]
    trace = (a_s * a).sum((-1, -2))
    a_mu = (a @ mean[:, None, None, :, None]).squeeze(-1)
    return trace + 2.0 * (d * a_mu).sum(-1) + (d * d).sum(-1)


def proposal_loss(pred, target, target_mask, mean, second) -> tuple[torch.Tensor, dict]:
    """Eq. 1: mean_i min_j cost + mean_j min_i cost, averaged over the batch. target_mask [B, M] marks
    the real (not padded) targets. Returns the loss and the mean p2g / g2p terms."""
    cost = pose_costs(pred, target, mean, second)
    big = torch.finfo(cost.dtype).max
    masked = torch.where(target_mask[:, None, :], cost, torch.full_like(cost, big))
    p2g = masked.min(dim=2).values.mean(1)
    g2p_each = cost.min(dim=1).values
    g2p = (g2p_each * target_mask).sum(1) / target_mask.sum(1).clamp_min(1)
    loss = (p2g + g2p).mean()
    return loss, {"p2g": float(p2g.detach().mean()), "g2p": float(g2p.detach().mean())}


def variance_loss(endpoints: torch.Tensor, assign: torch.Tensor, has_contacts: torch.Tensor) -> torch.Tensor:
    """Paper's variance term: for each ground-truth contact point, the variance of the predicted end-points
    (point + offset) of the points assigned to it; summed over contacts, averaged over the samples that
    have contacts. endpoints [B, N, 3]; assign [B, N] (contact index, -1 = none); has_contacts [B] bool."""
    b, n, _ = endpoints.shape
    valid = (assign >= 0) & has_contacts[:, None]
    if not bool(valid.any()):
        return endpoints.sum() * 0.0
    groups = int(assign.max()) + 1
    key = (torch.arange(b, device=assign.device)[:, None] * groups + assign.clamp_min(0))[valid]
    e = endpoints[valid]
    count = torch.zeros(b * groups, device=e.device).index_add_(0, key, torch.ones_like(key, dtype=e.dtype))
    total = torch.zeros(b * groups, 3, device=e.device, dtype=e.dtype).index_add_(0, key, e)
    centre = total / count.clamp_min(1)[:, None]
    sq = ((e - centre[key]) ** 2).sum(-1)
    var = torch.zeros(b * groups, device=e.device, dtype=e.dtype).index_add_(0, key, sq) / count.clamp_min(1)
    per_sample = var.reshape(b, groups).sum(1)
    return per_sample[has_contacts].mean()


def classifier_loss(out: dict, batch: dict) -> tuple[torch.Tensor, dict]:
    """Weighted multi-task loss. batch: stable [B] float, has_contacts [B] bool, contact_label [B, N] float,
    offset [B, N, 3] (m), offset_mask [B, N] bool, assign [B, N] long, points [B, N, 4]."""
    stable = F.binary_cross_entropy_with_logits(out["stable_logit"], batch["stable"])
    has = batch["has_contacts"]
    zero = out["stable_logit"].sum() * 0.0
    if bool(has.any()):
        contact = F.binary_cross_entropy_with_logits(out["contact_logit"][has], batch["contact_label"][has])
        omask = batch["offset_mask"] & has[:, None]
        if bool(omask.any()):
            offset = F.smooth_l1_loss(out["offset"][omask], batch["offset"][omask] / OFFSET_SCALE)
        else:
            offset = zero
        endpoints = batch["points"][..., :3] / OFFSET_SCALE + out["offset"]
        variance = variance_loss(endpoints, torch.where(omask, batch["assign"], -1), has)
    else:
        contact = offset = variance = zero
    parts = {"stable": stable, "contact": contact, "offset": offset, "variance": variance}
    loss = sum(WEIGHTS[k] * v for k, v in parts.items())
    return loss, {k: float(v.detach()) for k, v in parts.items()}


def roc_auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney, ties count one half); NaN without both classes."""
    labels = np.asarray(labels).astype(bool)
    scores = np.asarray(scores, dtype=np.float64)
    pos, neg = int(labels.sum()), int((~labels).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    i = 0
    while i < len(scores):
        j = i
        while j + 1 < len(scores) and sorted_scores[j + 1] == sorted_scores[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return float((ranks[labels].sum() - pos * (pos + 1) / 2.0) / (pos * neg))


def classifier_metrics(labels: np.ndarray, logits: np.ndarray, threshold: float = 0.8) -> dict:
    """Accuracy at 0.5, precision and acceptance rate at score > threshold, AUC."""
    labels = np.asarray(labels).astype(bool)
    scores = 1.0 / (1.0 + np.exp(-np.asarray(logits, dtype=np.float64)))
    accepted = scores > threshold
    return {
        "accuracy": float(np.mean((scores > 0.5) == labels)),
        "precision_at_0.8": float(labels[accepted].mean()) if accepted.any() else float("nan"),
        "accepted_at_0.8": float(accepted.mean()),
        "auc": roc_auc(labels, scores),
        "stable_fraction": float(labels.mean()),
    }
