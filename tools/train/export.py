"""Exports trained placement networks to ONNX with their manifest and the Rust replay fixture.

Owns: `models/placement-proposal.onnx`, `models/placement-classifier.onnx` (opset 17, float32,
dynamic N / B, BatchNorm folded, eval mode, stable head only), `models/manifest.json` and
`models/placement-fixture.json` (placement contract). Must not touch: training, datasets' contents.

    python tools/train/export.py --proposal out/train/proposal/best.pt \
        --classifier out/train/classifier/best.pt --out models/ [--data out/ds-train]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import warnings

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import nets  # noqa: E402
import preprocess  # noqa: E402

OPSET = 17
PROPOSAL_FILE = "placement-proposal.onnx"
CLASSIFIER_FILE = "placement-classifier.onnx"
FIXTURE_LIMIT = 200_000


def export_proposal(net: nets.ProposalNet, path: str) -> None:
    graph = nets.ProposalGraph(nets.fold_all(net)).eval()
    args = (torch.zeros(1, 1024, 3), torch.zeros(1, 1024, 3), torch.zeros(4, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph,
            args,
            path,
            input_names=["object_points", "support_points", "noise"],
            output_names=["poses"],
            dynamic_axes={"noise": {0: "N"}, "poses": {0: "N"}},
            opset_version=OPSET,
            dynamo=False,
            do_constant_folding=True,
        )


def export_classifier(net: nets.ClassifierNet, path: str) -> None:
    graph = nets.ClassifierGraph(nets.fold_all(net)).eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph,
            (torch.zeros(2, 2048, 4),),
            path,
            input_names=["points"],
            output_names=["stable_logit"],
            dynamic_axes={"points": {0: "B"}, "stable_logit": {0: "B"}},
            opset_version=OPSET,
            dynamo=False,
            do_constant_folding=True,
        )


def file_info(path: str) -> dict:
    with open(path, "rb") as f:
        blob = f.read()
    return {"path": os.path.basename(path), "sha256": hashlib.sha256(blob).hexdigest(), "bytes": len(blob)}


def graph_ops(path: str) -> list:
    import onnx

    return sorted({n.op_type for n in onnx.load(path).graph.node})


def rounded(a: np.ndarray, step: float | None) -> np.ndarray:
    """float32 values, optionally on a grid of `step` (to keep the fixture small), exactly as JSON reads them back."""
    a = np.asarray(a, dtype=np.float64)
    if step:
        a = np.round(a / step) * step
    return np.array(preprocess.json_floats(a), dtype=np.float64).astype(np.float32)


def fixture_inputs(data_root: str | None, seed: int = 0, items: int = 16) -> list:
    """Options for the fixture: (centred object, centred support (FPS order), 4 candidate transforms T_c
    (stable, unstable, stable, unstable where possible), source) for the first `items` validation items
    of the dataset, or one seeded random stand-in without a dataset."""
    rng = np.random.default_rng(seed)
    if data_root and os.path.isfile(os.path.join(data_root, "manifest.json")):
        import data as D

        sys.path.insert(0, os.path.join(os.path.dirname(HERE), "dataset"))
        from load import Dataset, centred_transform

        ds = Dataset(data_root)
        entries = [e for e in ds.items() if D.is_validation(e["index"])] or ds.items()
        options = []
        for entry in entries[:items]:
            item = ds.load_item(entry["name"])
            obj, o_off = preprocess.prepare(item.views("object", [0, 1]))
            sup, s_off = preprocess.prepare(item.views("support", [0, 1]))
            stable = np.flatnonzero(item.candidates["stable"] == 1)[:2].tolist()
            unstable = np.flatnonzero(item.candidates["stable"] == 0)[:2].tolist()
            picks = [i for pair in zip(stable + [None] * 2, unstable + [None] * 2) for i in pair if i is not None]
            picks = (picks + list(range(4)))[:4]
            tc = centred_transform(item.transforms(item.candidates["poses"][picks]), o_off, s_off)
            options.append((obj, sup, tc, f"{os.path.basename(os.path.normpath(data_root))}:{entry['name']}"))
        if options:
            return options
    obj = rng.normal(scale=[0.05, 0.01, 0.005], size=(1024, 3))
    sup = rng.normal(scale=[0.1, 0.1, 0.01], size=(1024, 3))
    obj, _ = preprocess.prepare(obj)
    sup, _ = preprocess.prepare(sup)
    tc = np.tile(np.eye(4), (4, 1, 1))
    tc[:, :3, 3] = rng.normal(scale=0.02, size=(4, 3))
    return [(obj, sup, tc, "seeded random")]


def classifier_inputs(o: np.ndarray, s: np.ndarray, tc: np.ndarray, b: int, step: float | None) -> np.ndarray:
    posed = o.astype(np.float64) @ tc[:b, :3, :3].transpose(0, 2, 1) + tc[:b, None, :3, 3]
    cls = np.zeros((b, 2048, 4), np.float32)
    cls[:, :1024, :3], cls[:, :1024, 3] = rounded(posed, step), 1.0
    cls[:, 1024:, :3] = s
    return cls


def knn_gap(points: np.ndarray, centroids: np.ndarray, k: int) -> float:
    """Smallest gap (m^2) between the k-th and (k+1)-th squared neighbour distance over the centroids: a
    tiny gap would let two runtimes pick different neighbours."""
    d = ((centroids[:, None, :].astype(np.float64) - points[None].astype(np.float64)) ** 2).sum(-1)
    d.sort(axis=1)
    return float((d[:, k] - d[:, k - 1]).min())


def fixture_knn_gap(o: np.ndarray, s: np.ndarray, cls: np.ndarray) -> float:
    """The smallest kNN gap of every grouping the two graphs do on the fixture's inputs."""
    gaps = []
    for cloud in (o, s):
        gaps += [knn_gap(cloud, cloud[:256], 32), knn_gap(cloud[:256], cloud[:64], 32)]
    for sample in cls:
        xyz = sample[:, :3]
        c1 = np.concatenate([xyz[:128], xyz[1024:1152]])
        gaps += [knn_gap(xyz, c1, 32), knn_gap(c1, np.concatenate([c1[:32], c1[128:160]]), 32)]
    return min(gaps)


def build_fixture(
    proposal: nets.ProposalNet, classifier: nets.ClassifierNet, data_root: str | None, batch: int | None = None
) -> dict:
    """Inputs and torch outputs (folded eval graphs) of the contract's placement-fixture.json. The largest
    classifier batch (4, 3, 2) and then the finest coordinate grid (none, 1e-5 m, 1e-4 m) that keep the file
    under 200 KB are used; JSON needs about 50 KB per [2048, 4] sample, so in practice batch 2 on the
    1e-5 m grid. `batch` forces a batch size (then the file may be larger)."""
    # The option whose kNN groupings are farthest from a tie (on the 1e-5 m grid, 2 samples).
    options = fixture_inputs(data_root)
    gaps = [
        fixture_knn_gap(
            rounded(o, 1e-5), rounded(s, 1e-5), classifier_inputs(rounded(o, 1e-5), rounded(s, 1e-5), t, 2, 1e-5)
        )
        for o, s, t, _ in options
    ]
    obj, sup, tc, source = options[int(np.argmax(gaps))]
    pgraph = nets.ProposalGraph(nets.fold_all(proposal)).eval()
    cgraph = nets.ClassifierGraph(nets.fold_all(classifier)).eval()
    noise = np.random.default_rng(1).normal(size=(8, 3))
    noise[0] = 0.0
    for b in [batch] if batch else (4, 3, 2):
        for step in (None, 1e-5, 1e-4):
            o, s, z = rounded(obj, step), rounded(sup, step), rounded(noise, 1e-4)
            cls = classifier_inputs(o, s, tc, b, step)
            with torch.no_grad():
                poses = pgraph(torch.from_numpy(o)[None], torch.from_numpy(s)[None], torch.from_numpy(z)).numpy()
                logits = cgraph(torch.from_numpy(cls)).numpy()[:, 0]
            fixture = {
                "format": "regrasp-placement-fixture",
                "version": 1,
                "source": source,
                "coordinate_grid_m": step,
                "min_knn_gap_m2": fixture_knn_gap(o, s, cls),
                "object_points": preprocess.json_floats(o),
                "support_points": preprocess.json_floats(s),
                "noise": preprocess.json_floats(z),
                "poses": preprocess.json_floats(poses),
                "classifier_points": preprocess.json_floats(cls),
                "stable_logit": preprocess.json_floats(logits),
            }
            if batch or len(json.dumps(fixture, separators=(",", ":"))) < FIXTURE_LIMIT:
                return fixture
    return fixture


def load_checkpoint(path: str, model: str):
    state = torch.load(path, map_location="cpu", weights_only=False)
    net = nets.ProposalNet() if model == "proposal" else nets.ClassifierNet()
    net.load_state_dict(state["model"])
    return net.eval(), state


def training_summary(state: dict | None) -> dict:
    if state is None:
        return {"note": "randomly initialised (no checkpoint)"}
    info = state.get("info", {})
    return {
        "steps": state.get("step"),
        "minutes": round(state.get("elapsed_s", 0.0) / 60.0, 2),
        "epochs": info.get("train_units") and round(state["step"] * info["args"]["batch"] / info["train_units"], 2),
        "seed": info.get("seed"),
        "batch": info.get("args", {}).get("batch"),
        "threads": info.get("args", {}).get("threads"),
        "parameters": info.get("parameters"),
        "train_items": info.get("train_items"),
        "val_items": info.get("val_items"),
        "train_units": info.get("train_units"),
        "val_metrics": state.get("metrics"),
        "torch": info.get("torch"),
    }


def export_all(proposal, classifier, out: str, p_state=None, c_state=None, data_root=None, fixture_batch=None) -> dict:
    os.makedirs(out, exist_ok=True)
    p_path, c_path = os.path.join(out, PROPOSAL_FILE), os.path.join(out, CLASSIFIER_FILE)
    export_proposal(proposal, p_path)
    export_classifier(classifier, c_path)
    info = (p_state or c_state or {}).get("info", {})
    manifest = {
        "format": "regrasp-placement-models",
        "version": 1,
        "architecture": nets.ARCHITECTURE,
        "points_per_cloud": preprocess.POINTS_PER_CLOUD,
        "opset": OPSET,
        "files": {"proposal": file_info(p_path), "classifier": file_info(c_path)},
        "inputs": {
            "proposal": {"object_points": [1, 1024, 3], "support_points": [1, 1024, 3], "noise": ["N", 3]},
            "classifier": {"points": ["B", 2048, 4]},
        },
        "outputs": {"proposal": {"poses": ["N", 6]}, "classifier": {"stable_logit": ["B", 1]}},
        "ops": {"proposal": graph_ops(p_path), "classifier": graph_ops(c_path)},
        "training": {
            "dataset": info.get("dataset") and os.path.relpath(info["dataset"], os.path.dirname(os.path.dirname(HERE))),
            "generator_version": info.get("dataset_generator_version"),
            "seed": info.get("dataset_seed"),
            "dataset_items": info.get("dataset_items"),
            "validation": "train items with index % 10 == 9",
            "proposal": training_summary(p_state),
            "classifier": training_summary(c_state),
        },
    }
    with open(os.path.join(out, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")
    fixture = build_fixture(proposal, classifier, data_root, fixture_batch)
    with open(os.path.join(out, "placement-fixture.json"), "w", encoding="utf-8") as f:
        json.dump(fixture, f, separators=(",", ":"))
        f.write("\n")
    return manifest


def main() -> int:
    p = argparse.ArgumentParser(description="Export the placement networks to ONNX (see the module docstring).")
    p.add_argument("--proposal", required=True)
    p.add_argument("--classifier", required=True)
    p.add_argument("--out", default="models")
    p.add_argument("--data", default=None, help="dataset for the fixture's clouds (default: the training dataset)")
    p.add_argument(
        "--fixture-batch", type=int, default=None, help="classifier samples in the fixture (default: fit 200 KB)"
    )
    args = p.parse_args()
    proposal, p_state = load_checkpoint(args.proposal, "proposal")
    classifier, c_state = load_checkpoint(args.classifier, "classifier")
    data_root = args.data or p_state.get("info", {}).get("dataset")
    manifest = export_all(proposal, classifier, args.out, p_state, c_state, data_root, args.fixture_batch)
    for key, f in manifest["files"].items():
        print(f"{key}: {os.path.join(args.out, f['path'])} {f['bytes']} bytes sha256 {f['sha256']}")
    size = os.path.getsize(os.path.join(args.out, "placement-fixture.json"))
    print(f"fixture: {os.path.join(args.out, 'placement-fixture.json')} {size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
