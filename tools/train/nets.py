"""The "regrasp-small-v2" PointNet++ networks of the placement contract (/work/notes/placement-contract.md).

Owns: the proposal network (two point encoders + noise branch + decoder to 6-vectors; unchanged since v1),
the v2 stability classifier (backbone, stable head, training-only feature-propagation/contact/offset heads),
the classifier's exact kNN rule (`classifier_neighbours`), BatchNorm folding and the export wrappers whose
forward is exactly the ONNX graph (`ProposalGraph`, `ClassifierGraph`). Must not touch: data loading,
losses, files.

Graph rules: the proposal groups by k nearest neighbours with torch.topk on explicitly written squared
distances (in the graph). The classifier takes its kNN indices as graph inputs (`neighbours1`,
`neighbours2`), computed outside the graph by `classifier_neighbours` (Rust implements the same rule), so
its graph has no TopK (tract's TopK fully sorts every row: 45 s per placement query in v1). Centroids are
prefixes of the FPS-ordered inputs; neighbours are gathered by a flattened index (ONNX Gather); no cdist,
einsum or scatter in the exported path.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

ARCHITECTURE = "regrasp-small-v2"

# Classifier v2 grouping (placement contract, "Classifier v2"): SA1 centroids = object rows 0..64 then
# support rows 1024..1088; SA2 centroids = SA1 centroids 0..16 then 64..80; k = 16 at both levels.
CLS_POINTS, CLS_HALF = 2048, 1024
CLS_SA1_PART, CLS_SA2_PART, CLS_K = 64, 16, 16


class Dense(nn.Module):
    """Linear on the last axis, optionally BatchNorm over every leading axis, optionally ReLU."""

    def __init__(self, cin: int, cout: int, bn: bool = True, relu: bool = True):
        super().__init__()
        self.linear = nn.Linear(cin, cout)
        self.bn = nn.BatchNorm1d(cout) if bn else None
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.linear(x)
        if self.bn is not None:
            shape = y.shape
            y = self.bn(y.reshape(-1, shape[-1])).reshape(shape)
        return torch.relu(y) if self.relu else y

    @torch.no_grad()
    def fold(self) -> None:
        """Folds the (eval-mode) BatchNorm into the linear layer and drops it."""
        if self.bn is None:
            return
        bn = self.bn
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        self.linear.weight.mul_(scale[:, None])
        self.linear.bias.copy_((self.linear.bias - bn.running_mean) * scale + bn.bias)
        self.bn = None


def mlp(cin: int, widths: list[int]) -> nn.Sequential:
    layers = []
    for w in widths:
        layers.append(Dense(cin, w))
        cin = w
    return nn.Sequential(*layers)


def square_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances [B, M, N] between a [B, M, 3] and b [B, N, 3]: |a|^2 - 2 a.b + |b|^2."""
    aa = (a * a).sum(-1, keepdim=True)
    bb = (b * b).sum(-1).unsqueeze(1)
    return aa + torch.matmul(a * -2.0, b.transpose(1, 2)) + bb


def knn(centroids: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices [B, M, k] of the k points nearest to each centroid (TopK, smallest first)."""
    return torch.topk(square_distances(centroids, points), k, dim=-1, largest=False, sorted=True).indices


def gather(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """values [B, N, C] at idx [B, M, k] -> [B, M, k, C], by one Gather on the flattened batch."""
    b, n, c = values.shape
    m, k = idx.shape[1], idx.shape[2]
    offsets = (torch.arange(b, device=idx.device) * n).reshape(-1, 1, 1)
    flat = values.reshape(-1, c)
    return flat[(idx + offsets).reshape(-1)].reshape(-1, m, k, c)


class SetAbstraction(nn.Module):
    """kNN grouping around given centroids, relative coordinates / scale (+ features), shared MLP, max."""

    def __init__(self, k: int, scale: float, cin: int, widths: list[int]):
        super().__init__()
        self.k, self.scale = k, scale
        self.mlp = mlp(cin, widths)

    def forward(self, xyz, feats, centroids, extra=None, idx=None):
        """idx [B, M, k] (neighbour indices into xyz) is computed by TopK in the graph when not given."""
        if idx is None:
            idx = knn(centroids, xyz, self.k)
        values = xyz if feats is None else torch.cat([xyz, feats], dim=-1)
        g = gather(values, idx)
        rel = (g[..., :3] - centroids.unsqueeze(2)) / self.scale
        parts = [rel, g[..., 3:]] if feats is not None else [rel]
        if extra is not None:  # a per-centroid feature, broadcast over the k neighbours
            parts.append(g[..., :1] * 0.0 + extra.unsqueeze(2))
        return torch.amax(self.mlp(torch.cat(parts, dim=-1)), dim=2)


class GroupAll(nn.Module):
    """[xyz / scale, features] of every point, shared MLP, max over points, then FC to out_dim."""

    def __init__(self, scale: float, cin: int, widths: list[int], out_dim: int):
        super().__init__()
        self.scale = scale
        self.mlp = mlp(cin, widths)
        self.fc = Dense(widths[-1], out_dim)

    def forward(self, xyz, feats):
        x = self.mlp(torch.cat([xyz / self.scale, feats], dim=-1))
        return self.fc(torch.amax(x, dim=1))


class Encoder(nn.Module):
    """Proposal encoder E: [B, 1024, 3] (centred, FPS order) -> [B, 128]."""

    def __init__(self):
        super().__init__()
        self.sa1 = SetAbstraction(32, 0.05, 3, [32, 32, 64])
        self.sa2 = SetAbstraction(32, 0.1, 3 + 64, [64, 64, 128])
        self.sa3 = GroupAll(0.2, 3 + 128, [128, 256], 128)

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        c1 = points[:, :256]
        f1 = self.sa1(points, None, c1)
        c2 = c1[:, :64]
        f2 = self.sa2(c1, f1, c2)
        return self.sa3(c2, f2)


class ProposalNet(nn.Module):
    """Object and support encoders, noise branch 3 -> 32 -> 64, decoder 320 -> 128 -> 64 -> 32 -> 6.

    The first decoder layer is one 320 -> 128 linear map applied to the three parts separately and
    summed (identical to applying it to their concatenation), so the encoder features broadcast over
    the noise rows without an Expand."""

    def __init__(self):
        super().__init__()
        self.object_encoder = Encoder()
        self.support_encoder = Encoder()
        self.noise = mlp(3, [32, 64])
        self.fuse = Dense(320, 128)
        self.decoder = nn.Sequential(Dense(128, 64), Dense(64, 32), Dense(32, 6, bn=False, relu=False))

    def decode(self, e_obj: torch.Tensor, e_sup: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """e_obj, e_sup [..., 1, 128] or [1, 128]; noise [..., r, 3] -> [..., r, 6]."""
        w, b = self.fuse.linear.weight, self.fuse.linear.bias
        y = e_obj @ w[:, :128].t() + e_sup @ w[:, 128:256].t() + self.noise(noise) @ w[:, 256:].t() + b
        if self.fuse.bn is not None:
            shape = y.shape
            y = self.fuse.bn(y.reshape(-1, shape[-1])).reshape(shape)
        return self.decoder(torch.relu(y))

    def forward(self, obj: torch.Tensor, sup: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Training form: obj, sup [B, 1024, 3], noise [B, r, 3] -> 6-vectors [B, r, 6]."""
        e_obj = self.object_encoder(obj).unsqueeze(1)
        e_sup = self.support_encoder(sup).unsqueeze(1)
        return self.decode(e_obj, e_sup, noise)


def knn_square_distances(centroids: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """f32 squared distances [B, M, N] of the contract's kNN rule: ((dx*dx + dy*dy) + dz*dz), dx = px - cx,
    each operation rounded to f32 (separate tensor ops, no fused multiply-add)."""
    c, p = centroids.float(), points.float()
    d = None
    for axis in range(3):
        delta = p[..., axis].contiguous()[:, None, :] - c[..., axis].contiguous()[:, :, None]
        d = delta * delta if d is None else d + delta * delta
    return d


def exact_knn(centroids: torch.Tensor, points: torch.Tensor, k: int, method: str = "select") -> torch.Tensor:
    """The contract's exact kNN rule: indices [B, M, k] (int64) of the k points of points [B, N, 3] nearest to
    each of centroids [B, M, 3] by `knn_square_distances`, ordered by (distance, index) ascending (ties: the
    lower index first), i.e. the first k of `torch.sort(d, stable=True)` (method "sort", the definition).
    method "select" (default, ~2x faster on CPU) gives the same indices: TopK finds the k-th smallest
    distance v; every point below v is in, the points at exactly v fill the remaining places lowest index
    first; the k chosen are then put in (distance, index) order by a stable sort of k values
    (`test_nets.py` checks both methods agree, ties included)."""
    with torch.no_grad():
        d = knn_square_distances(centroids, points)
        if method == "sort":
            return torch.sort(d, dim=-1, stable=True).indices[..., :k].contiguous()
        v = torch.topk(d, k, dim=-1, largest=False, sorted=True).values[..., k - 1 : k]
        below, at = d < v, d == v
        room = k - below.sum(-1, keepdim=True)
        chosen = below | (at & (torch.cumsum(at.to(torch.int32), dim=-1) <= room))
        n = d.shape[-1]
        index = torch.arange(n, device=d.device).expand_as(d)
        idx = torch.topk(torch.where(chosen, index, index + n), k, dim=-1, largest=False, sorted=True).indices
        order = torch.sort(torch.gather(d, -1, idx), dim=-1, stable=True).indices
        return torch.gather(idx, -1, order).contiguous()


def classifier_centroids1(values: torch.Tensor) -> torch.Tensor:
    """The 128 SA1 centroid rows of a [B, 2048, C] classifier tensor: rows 0..64 then 1024..1088."""
    return torch.cat([values[:, 0:CLS_SA1_PART], values[:, CLS_HALF : CLS_HALF + CLS_SA1_PART]], dim=1)


def classifier_centroids2(c1: torch.Tensor) -> torch.Tensor:
    """The 32 SA2 centroids of the [B, 128, C] SA1 centroids: 0..16 then 64..80."""
    return torch.cat([c1[:, 0:CLS_SA2_PART], c1[:, CLS_SA1_PART : CLS_SA1_PART + CLS_SA2_PART]], dim=1)


def classifier_neighbours(points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(neighbours1 [B, 128, 16] into the 2048 rows, neighbours2 [B, 32, 16] into the 128 SA1 centroids),
    int64, for classifier inputs points [B, 2048, 4] (only the xyz columns are used), by `exact_knn`."""
    xyz = points[..., :3]
    c1 = classifier_centroids1(xyz)
    return exact_knn(c1, xyz, CLS_K), exact_knn(classifier_centroids2(c1), c1, CLS_K)


class ClassifierNet(nn.Module):
    """Classifier v2 on [B, 2048, 4] (posed object rows 0..1024, support rows 1024..2048, mask column 3)."""

    def __init__(self):
        super().__init__()
        self.sa1 = SetAbstraction(CLS_K, 0.05, 3 + 1 + 1, [16, 16, 32])
        self.sa2 = SetAbstraction(CLS_K, 0.1, 3 + 32, [32, 32, 64])
        self.sa3 = GroupAll(0.2, 3 + 64, [128, 256], 128)
        self.stable_hidden = Dense(128, 64)
        self.dropout = nn.Dropout(0.2)
        self.stable_out = nn.Linear(64, 1)
        # Training-only heads (feature propagation SA2 -> SA1 -> points, then per-point contact / offset).
        self.fp2 = mlp(64 + 32, [64])
        self.fp1 = Dense(64 + 1, 32)
        self.contact_head = nn.Sequential(Dense(32, 32), Dense(32, 1, bn=False, relu=False))
        self.offset_head = nn.Sequential(Dense(32, 32), Dense(32, 3, bn=False, relu=False))

    def backbone(self, points: torch.Tensor, neighbours1=None, neighbours2=None):
        """neighbours1/2 as `classifier_neighbours` returns them (computed here when not given)."""
        if neighbours1 is None or neighbours2 is None:
            neighbours1, neighbours2 = classifier_neighbours(points)
        xyz, mask = points[..., :3], points[..., 3:4]
        c1, m1 = classifier_centroids1(xyz), classifier_centroids1(mask)
        f1 = self.sa1(xyz, mask, c1, extra=m1, idx=neighbours1)
        c2 = classifier_centroids2(c1)
        f2 = self.sa2(c1, f1, c2, idx=neighbours2)
        return xyz, mask, c1, f1, c2, f2, self.sa3(c2, f2)

    def stable_logit(self, g: torch.Tensor) -> torch.Tensor:
        return self.stable_out(self.dropout(self.stable_hidden(g)))

    def forward(self, points: torch.Tensor, neighbours1=None, neighbours2=None) -> dict:
        """Training form: {stable_logit [B], contact_logit [B, N], offset [B, N, 3] (units of OFFSET_SCALE)}."""
        xyz, mask, c1, f1, c2, f2, g = self.backbone(points, neighbours1, neighbours2)
        up1 = self.fp2(torch.cat([interpolate(c1, c2, f2), f1], dim=-1))
        # fp1 = Dense(65 -> 32) of [interpolated up1, mask]; interpolation is linear with weights summing
        # to 1, so the 64 -> 32 part is applied before interpolating (the same function, half the work).
        w, b = self.fp1.linear.weight, self.fp1.linear.bias
        width = up1.shape[-1]
        y = interpolate(xyz, c1, up1 @ w[:, :width].t()) + mask @ w[:, width:].t() + b
        if self.fp1.bn is not None:
            y = self.fp1.bn(y.reshape(-1, y.shape[-1])).reshape(y.shape)
        per_point = torch.relu(y)
        return {
            "stable_logit": self.stable_logit(g).squeeze(-1),
            "contact_logit": self.contact_head(per_point).squeeze(-1),
            "offset": self.offset_head(per_point),
        }


def interpolate(target: torch.Tensor, source: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
    """3-NN inverse-distance interpolation of feats [B, S, C] at source [B, S, 3] onto target [B, T, 3]."""
    dist, idx = torch.topk(square_distances(target, source), 3, dim=-1, largest=False)
    w = 1.0 / (dist.clamp_min(0.0) + 1e-8)
    w = w / w.sum(-1, keepdim=True)
    return (gather(feats, idx) * w.unsqueeze(-1)).sum(2)


def fold_all(module: nn.Module) -> nn.Module:
    """An eval-mode copy with every BatchNorm folded into its linear layer."""
    out = copy.deepcopy(module).eval()
    for m in out.modules():
        if isinstance(m, Dense):
            m.fold()
    return out


class ProposalGraph(nn.Module):
    """The exported proposal graph: object_points [1,1024,3], support_points [1,1024,3], noise [N,3] -> poses [N,6]."""

    def __init__(self, net: ProposalNet):
        super().__init__()
        self.net = net

    def forward(self, object_points, support_points, noise):
        e_obj = self.net.object_encoder(object_points)
        e_sup = self.net.support_encoder(support_points)
        return self.net.decode(e_obj, e_sup, noise)


class ClassifierGraph(nn.Module):
    """The exported classifier graph: points [B,2048,4], neighbours1 [B,128,16], neighbours2 [B,32,16] (int64,
    `classifier_neighbours`) -> stable_logit [B,1] (stable head only; no TopK in the graph)."""

    def __init__(self, net: ClassifierNet):
        super().__init__()
        self.net = net

    def forward(self, points, neighbours1, neighbours2):
        return self.net.stable_logit(self.net.backbone(points, neighbours1, neighbours2)[-1])


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
