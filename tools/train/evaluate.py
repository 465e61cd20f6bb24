"""Validation metrics of the exported ONNX models (what Rust loads), on the train split's validation slice.

Owns: replaying `models/placement-*.onnx` with onnxruntime on every validation item (views 0 + 1, no
augmentation): proposal mean min distances (Eq. 1 terms as RMS point distances) and classifier accuracy,
precision at score > 0.8, AUC over every filtered validation candidate (the classifier's neighbour
indices by `nets.classifier_neighbours`, as Rust computes them). Must not touch: the test split.

    python tools/train/evaluate.py --models models/ --data out/ds-train [--threads 1] [--out FILE.json] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import data as D  # noqa: E402
import losses as L  # noqa: E402
import nets  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description="Validation metrics of the exported models (see the module docstring).")
    p.add_argument("--models", default="models")
    p.add_argument("--data", default="out/ds-train")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--poses", type=int, default=128)
    p.add_argument("--out", default=None)
    p.add_argument("--cache", default=os.path.join("out", "train", "cache"), help="FPS cache folder")
    args = p.parse_args()
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = args.threads
    torch.set_num_threads(args.threads)
    prop = ort.InferenceSession(os.path.join(args.models, "placement-proposal.onnx"), opts)
    cls = ort.InferenceSession(os.path.join(args.models, "placement-classifier.onnx"), opts)
    data = D.TrainData(args.data, cache_dir=args.cache)
    t0 = time.time()
    noise = np.random.default_rng(12345).normal(size=(args.poses, 3)).astype(np.float32)
    noise[0] = 0.0
    g2p, p2g = [], []
    for rec in data.val_items:
        s = D.proposal_sample(data, rec, None, train=False)
        poses = prop.run(
            None, {"object_points": s["object"][None], "support_points": s["support"][None], "noise": noise}
        )[0]
        pts = torch.from_numpy(s["clean"][None].astype(np.float32))
        mean, second = L.point_moments(pts)
        targets = torch.from_numpy(s["targets"][None].astype(np.float32))
        cost = L.pose_costs(torch.from_numpy(poses)[None], targets, mean, second)[0].clamp_min(0).sqrt()
        g2p.append(float(cost.min(0).values.mean()))
        p2g.append(float(cost.min(1).values.mean()))
    t1 = time.time()
    labels, logits = [], []
    cands = D.classifier_candidates(data.val_items)
    for i in range(0, len(cands), 64):
        batch = D.collate_classifier([D.classifier_sample(data, r, c, None, train=False) for r, c in cands[i : i + 64]])
        nb1, nb2 = nets.classifier_neighbours(torch.from_numpy(batch["points"]))
        feeds = {"points": batch["points"], "neighbours1": nb1.numpy(), "neighbours2": nb2.numpy()}
        logits.append(cls.run(None, feeds)[0][:, 0])
        labels.append(batch["stable"])
    metrics = L.classifier_metrics(np.concatenate(labels), np.concatenate(logits))
    result = {
        "validation_items": len(data.val_items),
        "proposal": {
            "poses_per_item": args.poses,
            "gt_to_pred_rms_m": float(np.mean(g2p)),
            "pred_to_gt_rms_m": float(np.mean(p2g)),
        },
        "classifier": {"candidates": len(cands), **metrics},
        "seconds": {"proposal": round(t1 - t0, 1), "classifier": round(time.time() - t1, 1)},
    }
    print(json.dumps(result, indent=1))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
