"""Tests of export.py: a small randomly initialised pair of networks (with non-trivial BatchNorm
statistics) is exported to a temporary folder; onnxruntime must match torch within 1e-4 for both
graphs at several dynamic sizes, the graphs use only the allowed ops, and the manifest and the replay
fixture follow the contract."""

from __future__ import annotations

import hashlib
import json
import os
import sys

import numpy as np
import pytest
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import export  # noqa: E402
import nets  # noqa: E402

ort = pytest.importorskip("onnxruntime")
ALLOWED = {
    "MatMul", "Gemm", "Add", "Mul", "Sub", "Div", "Relu", "ReduceMax", "ReduceSum", "TopK", "Gather", "Slice",
    "Concat", "Reshape", "Unsqueeze", "Expand", "Transpose", "Constant", "Shape", "Cast", "Range",
}  # fmt: skip


def randomise(net):
    g = torch.Generator().manual_seed(0)
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.copy_(torch.rand(m.num_features, generator=g) * 0.2 - 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.bias.data.copy_(torch.rand(m.num_features, generator=g) * 0.2 - 0.1)
    return net.eval()


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    torch.manual_seed(0)
    out = str(tmp_path_factory.mktemp("models"))
    p, c = randomise(nets.ProposalNet()), randomise(nets.ClassifierNet())
    manifest = export.export_all(p, c, out, data_root=None)
    return out, p, c, manifest


def clouds(rng, b):
    pts = rng.normal(scale=[0.05, 0.03, 0.01], size=(b, 1024, 3)).astype(np.float32)
    pts[..., 2] -= pts[..., 2].min(-1, keepdims=True)
    return pts


def test_proposal_graph_matches_torch(exported):
    out, p, _, _ = exported
    sess = ort.InferenceSession(os.path.join(out, export.PROPOSAL_FILE))
    rng = np.random.default_rng(0)
    obj, sup = clouds(rng, 1), clouds(rng, 1)
    for n in (1, 5):
        noise = rng.normal(size=(n, 3)).astype(np.float32)
        got = sess.run(None, {"object_points": obj, "support_points": sup, "noise": noise})[0]
        with torch.no_grad():
            ref = p(torch.from_numpy(obj), torch.from_numpy(sup), torch.from_numpy(noise)[None])[0].numpy()
        assert got.shape == (n, 6) and np.abs(got - ref).max() < 1e-4


def test_classifier_graph_matches_torch(exported):
    out, _, c, _ = exported
    sess = ort.InferenceSession(os.path.join(out, export.CLASSIFIER_FILE))
    rng = np.random.default_rng(1)
    for b in (1, 5):
        pts = np.zeros((b, 2048, 4), np.float32)
        pts[:, :1024, :3], pts[:, :1024, 3] = clouds(rng, b), 1.0
        pts[:, 1024:, :3] = clouds(rng, b) * 2
        got = sess.run(None, {"points": pts})[0]
        with torch.no_grad():
            ref = c(torch.from_numpy(pts))["stable_logit"].numpy()
        assert got.shape == (b, 1) and np.abs(got[:, 0] - ref).max() < 1e-4


def test_graphs_use_only_allowed_ops_and_no_batchnorm(exported):
    _, _, _, manifest = exported
    for name, ops in manifest["ops"].items():
        assert set(ops) <= ALLOWED, (name, set(ops) - ALLOWED)


def test_manifest_and_fixture(exported):
    out, _, _, manifest = exported
    assert manifest["format"] == "regrasp-placement-models" and manifest["version"] == 1
    assert manifest["architecture"] == "regrasp-small-v1" and manifest["points_per_cloud"] == 1024
    for entry in manifest["files"].values():
        blob = open(os.path.join(out, entry["path"]), "rb").read()
        assert entry["bytes"] == len(blob) and entry["sha256"] == hashlib.sha256(blob).hexdigest()
        assert len(blob) <= 20 * 1024 * 1024
    path = os.path.join(out, "placement-fixture.json")
    assert os.path.getsize(path) < 200_000
    fx = json.load(open(path))
    assert np.array(fx["object_points"]).shape == (1024, 3) and np.array(fx["noise"]).shape == (8, 3)
    assert np.all(np.array(fx["noise"])[0] == 0) and np.array(fx["poses"]).shape == (8, 6)
    cls = np.array(fx["classifier_points"], np.float32)
    assert cls.shape[1:] == (2048, 4) and len(fx["stable_logit"]) == cls.shape[0]
    got = ort.InferenceSession(os.path.join(out, export.CLASSIFIER_FILE)).run(None, {"points": cls})[0][:, 0]
    assert np.abs(got - np.array(fx["stable_logit"])).max() < 1e-4
    feeds = {k: np.array(fx[k], np.float32) for k in ("object_points", "support_points", "noise")}
    feeds["object_points"], feeds["support_points"] = feeds["object_points"][None], feeds["support_points"][None]
    got = ort.InferenceSession(os.path.join(out, export.PROPOSAL_FILE)).run(None, feeds)[0]
    assert np.abs(got - np.array(fx["poses"])).max() < 1e-4
