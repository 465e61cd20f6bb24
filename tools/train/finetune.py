"""Fine-tuning the shipped stability classifier on the learned placer's own judged placements.

Owns: rebuilding the exported classifier graph as a trainable (BatchNorm-folded) `ClassifierNet` from
its ONNX file, reading the JSON Lines of `regrasp eval placement --judged-out` into extra classifier
candidates of the train split, and the fine-tuning task `train.py classifier-finetune` runs. Must not
touch: the test split (refused by `data.TrainData`), the network definitions, the training loop.

Why: the classifier was trained on the dataset's candidates (stable poses and their perturbations).
The placements that the proposal network and CEM actually bring to it are another distribution, and
the placer's errors are concentrated there (tools tipping out of mugs, heads turned into box walls).
Judging those placements in physics gives labels exactly where the classifier is wrong:

    regrasp eval placement --data out/ds-train --methods learned --rounds 1 --include-table \
        --threshold 0.5 --pool-proposals 1 --pool-turns 4 --judged-out out/hard/judged.jsonl --out out/hard/report.md
    python tools/train/train.py classifier-finetune --data out/ds-train --out out/train/classifier-ft \
        --init-onnx models/placement-classifier.onnx --judged out/hard/judged.jsonl --lr 2e-4 --minutes 20

The exported graph has the stable path only, with BatchNorm folded into the linear layers, so the
fine-tuned network is that path without BatchNorm, trained on the stable loss alone (the contact and
offset heads are not in the file). Judged placements of validation items (index % 10 == 9) only
validate.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import losses as L  # noqa: E402
import nets  # noqa: E402

# The stable path's linear layers in the order the ONNX export writes their weights: the MatMul
# initializers (stored transposed, [in, out]) of the set-abstraction MLPs, then the named Gemm ones.
MATMUL_LAYERS = [f"sa1.mlp.{i}" for i in range(3)] + [f"sa2.mlp.{i}" for i in range(3)] + ["sa3.mlp.0", "sa3.mlp.1"]


def folded_classifier() -> nets.ClassifierNet:
    """A classifier whose Dense layers have no BatchNorm (the form of the exported graph), in train mode."""
    net = nets.fold_all(nets.ClassifierNet())
    return net.train()


def classifier_from_onnx(path: str) -> nets.ClassifierNet:
    """The stable path of an exported classifier graph as a folded `ClassifierNet` (the training-only heads
    keep their random initialisation and are not used). Raises ValueError naming the file and the tensor
    when the graph does not have the expected weights."""
    import onnx
    from onnx import numpy_helper

    model = onnx.load(path)
    weights = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    matmuls = [name for name in (t.name for t in model.graph.initializer) if name.startswith("onnx::MatMul_")]
    matmuls.sort(key=lambda n: int(n.rsplit("_", 1)[1]))
    if len(matmuls) != len(MATMUL_LAYERS):
        raise ValueError(f"{path}: {len(matmuls)} MatMul weights, expected {len(MATMUL_LAYERS)} (classifier v2 graph)")
    net = folded_classifier()
    state = net.state_dict()
    loaded = {}
    for layer, name in zip(MATMUL_LAYERS, matmuls):
        loaded[f"{layer}.linear.weight"] = weights[name].T
    for key in state:
        if f"net.{key}" in weights:
            loaded[key] = weights[f"net.{key}"]
    for key, value in state.items():
        if not key.startswith(("sa1.", "sa2.", "sa3.", "stable_")):
            continue
        if key not in loaded:
            raise ValueError(f"{path}: no weight for {key} (expected initializer net.{key} or a MatMul weight)")
        if tuple(loaded[key].shape) != tuple(value.shape):
            raise ValueError(f"{path}: {key} has shape {tuple(loaded[key].shape)}, expected {tuple(value.shape)}")
        state[key] = torch.from_numpy(np.array(loaded[key], dtype=np.float32))
    net.load_state_dict(state)
    return net


def read_judged(path: str) -> list:
    """The lines of a `--judged-out` file: dicts with item, index, object_in_support (16 numbers, row-major,
    or 4 x 4), stable.
    Raises ValueError naming the file, line and field of a malformed line."""
    out = []
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
                pose = np.asarray(row["object_in_support"], dtype=np.float64)
                if pose.size != 16 or not np.isfinite(pose).all():
                    raise ValueError(f"object_in_support has shape {pose.shape}, expected 16 finite numbers (4 x 4)")
                pose = pose.reshape(4, 4)  # row-major, as the Rust side writes it
                out.append({"item": str(row["item"]), "pose": pose, "stable": bool(row["stable"])})
            except (KeyError, TypeError, ValueError) as e:
                raise ValueError(f"{path}:{number}: {e!r} (expected a line of regrasp eval placement --judged-out)")
    return out


def add_judged(data: D.TrainData, rows: list) -> tuple[list, list]:
    """Appends the judged placements to their items' candidates (kept, no contact labels) and returns the
    (record, candidate) pairs of the train items and of the validation items."""
    by_name = {r.name: r for r in data.records}
    missing = sorted({row["item"] for row in rows} - set(by_name))
    if missing:
        raise ValueError(f"judged placements of items not in {data.root}: {', '.join(missing[:5])}")
    grouped: dict[str, list] = {}
    for row in rows:
        grouped.setdefault(row["item"], []).append(row)
    train, val = [], []
    for name, group in grouped.items():
        rec = by_name[name]
        item = data.dataset.load_item(name)
        first = rec.candidate_transforms.shape[0]
        poses = np.stack([g["pose"] for g in group])
        rec.candidate_transforms = np.concatenate([rec.candidate_transforms, item.transforms(poses)])
        labels = np.array([1 if g["stable"] else 0 for g in group], dtype=rec.stable.dtype)
        rec.stable = np.concatenate([rec.stable, labels])
        rec.contact = np.concatenate([rec.contact, np.zeros(len(group), dtype=rec.contact.dtype)])
        rec.keep = np.concatenate([rec.keep, np.ones(len(group), dtype=bool)])
        rec.contacts_world.extend(np.zeros((0, 3)) for _ in group)
        pairs = [(rec, first + i) for i in range(len(group))]
        (val if D.is_validation(rec.index) else train).extend(pairs)
    return train, val


def stable_logit(net: nets.ClassifierNet, points: torch.Tensor) -> torch.Tensor:
    """The stable logit [B] of the stable path alone (what the exported graph computes)."""
    return net.stable_logit(net.backbone(points)[-1]).squeeze(-1)


class FinetuneTask:
    """`train.py classifier-finetune`: the exported classifier's stable path, trained on the dataset's
    candidates plus the judged placements, stable BCE only; validated on both kinds of the validation
    items separately, chosen by the judged ones' BCE (the distribution the placer meets)."""

    name = "classifier-finetune"

    def __init__(self, data: D.TrainData, args):
        if not args.init_onnx or not args.judged:
            raise SystemExit("classifier-finetune needs --init-onnx FILE and --judged FILE")
        self.data, self.args = data, args
        self.net = classifier_from_onnx(args.init_onnx)
        # The dataset's own candidates first: add_judged appends to the same records.
        originals = D.classifier_candidates(data.train_items)
        val_orig = D.classifier_candidates(data.val_items)
        judged_train, judged_val = add_judged(data, read_judged(args.judged))
        self.items = originals + judged_train
        print(f"finetune: {len(originals)} dataset candidates + {len(judged_train)} judged placements", flush=True)
        pick = np.random.default_rng(777)
        chosen = sorted(pick.permutation(len(val_orig))[: args.val_size])
        self.val = {"dataset": self._collate([val_orig[i] for i in chosen])}
        if judged_val:
            chosen = sorted(pick.permutation(len(judged_val))[: args.val_size])
            self.val["judged"] = self._collate([judged_val[i] for i in chosen])

    def _collate(self, pairs: list) -> dict:
        return D.collate_classifier([D.classifier_sample(self.data, r, i, None, train=False) for r, i in pairs])

    def units(self) -> int:
        return len(self.items)

    def batch(self, order, rng):
        return D.collate_classifier([D.classifier_sample(self.data, *self.items[i], rng, train=True) for i in order])

    def loss(self, batch, rng, device):
        points = torch.from_numpy(np.ascontiguousarray(batch["points"])).to(device)
        labels = torch.from_numpy(np.ascontiguousarray(batch["stable"])).to(device)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(stable_logit(self.net, points), labels)
        return loss, {"stable": float(loss.detach())}

    @torch.no_grad()
    def validate(self, device) -> dict:
        self.net.eval()
        metrics = {}
        for kind, val in self.val.items():
            logits = []
            for i in range(0, len(val["stable"]), 64):
                pts = torch.from_numpy(val["points"][i : i + 64]).to(device)
                logits.append(stable_logit(self.net, pts).cpu().numpy())
            logits = np.concatenate(logits)
            for k, v in L.classifier_metrics(val["stable"], logits).items():
                metrics[f"val_{kind}_{k}"] = v
            bce = torch.nn.functional.binary_cross_entropy_with_logits(
                torch.from_numpy(logits), torch.from_numpy(val["stable"])
            )
            metrics[f"val_{kind}_bce"] = float(bce)
        self.net.train()
        return metrics

    def better(self, new: dict, old: dict | None) -> bool:
        key = "val_judged_bce" if "judged" in self.val else "val_dataset_bce"
        return old is None or new[key] < old[key]

