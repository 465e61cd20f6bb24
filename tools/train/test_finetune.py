"""Tests of finetune.py: the exported classifier rebuilt from its ONNX file computes what the file does,
judged placements become candidates of their items in the dataset's own convention, and a malformed
judged file is named by line."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import export  # noqa: E402
import finetune  # noqa: E402
import nets  # noqa: E402
from test_data import dataset  # noqa: E402,F401  (the tiny dataset fixture)

SHIPPED = os.path.join(REPO, "models", "placement-classifier.onnx")


def random_inputs(b: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = np.zeros((b, 2048, 4), np.float32)
    pts[:, :, :3] = rng.normal(0, 0.05, (b, 2048, 3))
    pts[:, :1024, 3] = 1.0
    return pts


def onnx_logits(path: str, pts: np.ndarray) -> np.ndarray:
    import onnxruntime as ort

    n1, n2 = nets.classifier_neighbours(torch.from_numpy(pts))
    feeds = {"points": pts, "neighbours1": n1.numpy(), "neighbours2": n2.numpy()}
    return ort.InferenceSession(path).run(None, feeds)[0][:, 0]


def torch_logits(net, pts: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return finetune.stable_logit(net.eval(), torch.from_numpy(pts)).numpy()


def test_an_exported_classifier_is_rebuilt_exactly(tmp_path):
    torch.manual_seed(3)
    net = nets.ClassifierNet()
    for m in net.modules():  # non-trivial BatchNorm statistics, so folding matters
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 2.0)
    net.eval()
    path = str(tmp_path / "classifier.onnx")
    export.export_classifier(net, path)
    rebuilt = finetune.classifier_from_onnx(path)
    pts = random_inputs(3, 1)
    want = torch_logits(net, pts)
    assert np.abs(torch_logits(rebuilt, pts) - want).max() < 1e-4
    assert np.abs(onnx_logits(path, pts) - want).max() < 1e-4


def test_the_shipped_classifier_is_rebuilt_and_trainable():
    net = finetune.classifier_from_onnx(SHIPPED)
    pts = random_inputs(2, 2)
    assert np.abs(torch_logits(net, pts) - onnx_logits(SHIPPED, pts)).max() < 1e-4
    net.train()
    loss = torch.nn.functional.binary_cross_entropy_with_logits(
        finetune.stable_logit(net, torch.from_numpy(pts)), torch.tensor([1.0, 0.0])
    )
    loss.backward()
    assert net.sa1.mlp[0].linear.weight.grad is not None
    assert all(m.bn is None for m in net.modules() if isinstance(m, nets.Dense))


def test_judged_placements_become_candidates_of_their_items(dataset, tmp_path):  # noqa: F811
    shared, cache = dataset
    data = D.TrainData(shared.root, cache_dir=cache, log=lambda *_: None)  # its own records to extend
    rec = data.records[0]
    item = data.dataset.load_item(rec.name)
    before = rec.candidate_transforms.shape[0]
    pose = item.candidates["poses"][0]
    path = tmp_path / "judged.jsonl"
    rows = [
        {"item": rec.name, "index": rec.index, "object_in_support": pose.tolist(), "stable": True},
        {"item": rec.name, "index": rec.index, "object_in_support": pose.reshape(-1).tolist(), "stable": False},
    ]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    train, val = finetune.add_judged(data, finetune.read_judged(str(path)))
    pairs = train if not D.is_validation(rec.index) else val
    assert [i for _, i in pairs] == [before, before + 1]
    # The same object-in-support pose (nested or flat row-major) gives the same world transform as the dataset's own candidate.
    assert np.allclose(rec.candidate_transforms[before], rec.candidate_transforms[0])
    assert list(rec.stable[before:]) == [1, 0] and rec.keep[before:].all()
    sample = D.classifier_sample(data, rec, before + 1, None, train=False)
    original = D.classifier_sample(data, rec, 0, None, train=False)
    assert np.allclose(sample["points"], original["points"])
    assert sample["stable"] == 0.0 and not sample["has_contacts"]


def test_a_malformed_judged_line_is_named(tmp_path):
    path = tmp_path / "judged.jsonl"
    good = {"item": "x", "object_in_support": np.eye(4).tolist(), "stable": True}
    path.write_text(json.dumps(good) + "\n" + json.dumps({"item": "x", "stable": True}) + "\n")
    with pytest.raises(ValueError, match=r"judged.jsonl:2:.*object_in_support"):
        finetune.read_judged(str(path))
    path.write_text(json.dumps(dict(good, object_in_support=[[1, 0], [0, 1]])) + "\n")
    with pytest.raises(ValueError, match=r":1:.*4 x 4"):
        finetune.read_judged(str(path))
