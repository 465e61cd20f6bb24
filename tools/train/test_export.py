"""Tests of export.py: a small randomly initialised pair of networks (with non-trivial BatchNorm
statistics) is exported to a temporary folder; onnxruntime must match torch within 1e-4 for both
graphs at several dynamic sizes, the graphs use only the allowed ops (no TopK in the v2 classifier), a
reused proposal graph is copied byte for byte, and the manifest and the replay fixture follow the
contract."""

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


def classifier_feeds(pts: np.ndarray) -> dict:
    nb1, nb2 = nets.classifier_neighbours(torch.from_numpy(pts))
    return {"points": pts, "neighbours1": nb1.numpy(), "neighbours2": nb2.numpy()}


def test_classifier_graph_matches_torch(exported):
    out, _, c, _ = exported
    sess = ort.InferenceSession(os.path.join(out, export.CLASSIFIER_FILE))
    assert [(i.name, i.type) for i in sess.get_inputs()] == [
        ("points", "tensor(float)"),
        ("neighbours1", "tensor(int64)"),
        ("neighbours2", "tensor(int64)"),
    ]
    rng = np.random.default_rng(1)
    for b in (1, 5):
        pts = np.zeros((b, 2048, 4), np.float32)
        pts[:, :1024, :3], pts[:, :1024, 3] = clouds(rng, b), 1.0
        pts[:, 1024:, :3] = clouds(rng, b) * 2
        feeds = classifier_feeds(pts)
        assert feeds["neighbours1"].shape == (b, 128, 16) and feeds["neighbours2"].shape == (b, 32, 16)
        got = sess.run(None, feeds)[0]
        with torch.no_grad():  # the training forward computes the same indices itself
            ref = c(torch.from_numpy(pts))["stable_logit"].numpy()
        assert got.shape == (b, 1) and np.abs(got[:, 0] - ref).max() < 1e-4
        # The graph really uses the given indices: other neighbours give another logit.
        other = dict(feeds, neighbours1=np.full_like(feeds["neighbours1"], 5))
        assert np.abs(sess.run(None, other)[0] - got).max() > 1e-4


def test_graphs_use_only_allowed_ops_and_no_batchnorm(exported):
    _, _, _, manifest = exported
    for name, ops in manifest["ops"].items():
        assert set(ops) <= ALLOWED, (name, set(ops) - ALLOWED)
    assert "TopK" not in manifest["ops"]["classifier"]


def test_reused_proposal_graph_is_copied_byte_for_byte(exported, tmp_path):
    out, p, c, manifest = exported
    again = export.export_all(p, c, str(tmp_path), proposal_onnx=os.path.join(out, export.PROPOSAL_FILE))
    assert again["files"]["proposal"] == manifest["files"]["proposal"]
    copied = (tmp_path / export.PROPOSAL_FILE).read_bytes()
    assert copied == open(os.path.join(out, export.PROPOSAL_FILE), "rb").read()
    # A proposal graph that is not the given checkpoint's is refused.
    torch.manual_seed(1)
    other = randomise(nets.ProposalNet())
    with pytest.raises(SystemExit, match="poses differ"):
        export.export_all(other, c, str(tmp_path / "other"), proposal_onnx=os.path.join(out, export.PROPOSAL_FILE))


def test_a_classifier_exported_beside_a_reused_proposal_graph_without_its_checkpoint(exported, tmp_path):
    out, p, c, manifest = exported
    source = os.path.join(out, export.PROPOSAL_FILE)
    again = export.export_all(None, c, str(tmp_path), proposal_onnx=source)
    assert again["files"] == manifest["files"]
    # The proposal's training record comes from the manifest beside the reused graph.
    assert again["training"]["proposal"] == manifest["training"]["proposal"]
    fixture = json.load(open(tmp_path / "placement-fixture.json"))
    original = json.load(open(os.path.join(out, "placement-fixture.json")))
    assert np.abs(np.array(fixture["poses"]) - np.array(original["poses"])).max() < 1e-4
    # Without a manifest listing that graph, there is nothing to describe its training by.
    lone = tmp_path / "lone"
    lone.mkdir()
    (lone / export.PROPOSAL_FILE).write_bytes(open(source, "rb").read())
    with pytest.raises(SystemExit, match="no manifest.json"):
        export.export_all(None, c, str(tmp_path / "elsewhere"), proposal_onnx=str(lone / export.PROPOSAL_FILE))


def test_manifest_and_fixture(exported):
    out, _, _, manifest = exported
    assert manifest["format"] == "regrasp-placement-models" and manifest["version"] == 1
    assert manifest["architecture"] == "regrasp-small-v2" and manifest["points_per_cloud"] == 1024
    assert manifest["inputs"]["classifier"] == {
        "points": ["B", 2048, 4],
        "neighbours1": ["B", 128, 16],
        "neighbours2": ["B", 32, 16],
    }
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
    nb1, nb2 = np.array(fx["classifier_neighbours1"]), np.array(fx["classifier_neighbours2"])
    assert nb1.shape == (len(cls), 128, 16) and nb2.shape == (len(cls), 32, 16)
    feeds = classifier_feeds(cls)  # recomputed from the points as read back from JSON: the same indices
    assert np.array_equal(feeds["neighbours1"], nb1) and np.array_equal(feeds["neighbours2"], nb2)
    got = ort.InferenceSession(os.path.join(out, export.CLASSIFIER_FILE)).run(None, feeds)[0][:, 0]
    assert np.abs(got - np.array(fx["stable_logit"])).max() < 1e-4
    feeds = {k: np.array(fx[k], np.float32) for k in ("object_points", "support_points", "noise")}
    feeds["object_points"], feeds["support_points"] = feeds["object_points"][None], feeds["support_points"][None]
    got = ort.InferenceSession(os.path.join(out, export.PROPOSAL_FILE)).run(None, feeds)[0]
    assert np.abs(got - np.array(fx["poses"])).max() < 1e-4
