"""Exports trained placement networks to ONNX with their manifest and the Rust replay fixture.

Owns: `models/placement-proposal.onnx`, `models/placement-classifier.onnx` (opset 17, float32,
dynamic N / B, BatchNorm folded, eval mode, stable head only; the classifier takes its kNN indices as
inputs, architecture "regrasp-small-v2"), `models/manifest.json` and `models/placement-fixture.json`
(placement contract). Must not touch: training, datasets' contents.

    python tools/train/export.py --proposal out/train/proposal/best.pt \
        --classifier out/train/classifier-v2/best.pt --out models/ [--data out/ds-train] \
        [--proposal-onnx models/placement-proposal.onnx]

`--proposal-onnx FILE` reuses an already exported proposal graph (copied byte for byte, its sha256 goes
into the manifest) instead of exporting it again; the checkpoint given by `--proposal` must be the one it
was exported from (the fixture's poses come from it, and the export checks the file reproduces them).
Without `--proposal`, the fixture's poses come from the file itself (onnxruntime) and its training record
from the manifest.json beside that file that lists the same sha256 (a fine-tuned classifier beside
the shipped proposal graph).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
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
    points = torch.from_numpy(np.random.default_rng(0).normal(scale=0.05, size=(2, 2048, 4)).astype(np.float32))
    nb1, nb2 = nets.classifier_neighbours(points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph,
            (points, nb1, nb2),
            path,
            input_names=["points", "neighbours1", "neighbours2"],
            output_names=["stable_logit"],
            dynamic_axes={
                "points": {0: "B"},
                "neighbours1": {0: "B"},
                "neighbours2": {0: "B"},
                "stable_logit": {0: "B"},
            },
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
    """The smallest kNN gap of every grouping on the fixture's inputs: the proposal graph's (TopK, k = 32) and
    the classifier's neighbour indices (k = 16, computed outside the graph by the exact rule)."""
    gaps = []
    for cloud in (o, s):
        gaps += [knn_gap(cloud, cloud[:256], 32), knn_gap(cloud[:256], cloud[:64], 32)]
    half, p1, p2, k = nets.CLS_HALF, nets.CLS_SA1_PART, nets.CLS_SA2_PART, nets.CLS_K
    for sample in cls:
        xyz = sample[:, :3]
        c1 = np.concatenate([xyz[:p1], xyz[half : half + p1]])
        gaps += [knn_gap(xyz, c1, k), knn_gap(c1, np.concatenate([c1[:p2], c1[p1 : p1 + p2]]), k)]
    return min(gaps)


def onnx_proposer(path: str):
    """`propose(object [1, 1024, 3], support [1, 1024, 3], noise [N, 3]) -> poses [N, 6]` of an exported
    proposal graph, run by onnxruntime: the fixture's reference when the graph is reused without its
    checkpoint."""
    import onnxruntime as ort

    session = ort.InferenceSession(path)

    def propose(o, s, z):
        feeds = {"object_points": o.numpy(), "support_points": s.numpy(), "noise": z.numpy().astype(np.float32)}
        return torch.from_numpy(session.run(None, feeds)[0])

    return propose


def build_fixture(
    proposal, classifier: nets.ClassifierNet, data_root: str | None, batch: int | None = None
) -> dict:
    """Inputs and torch outputs (folded eval graphs; `proposal` may instead be `onnx_proposer` of a reused
    graph) of the contract's placement-fixture.json, with the
    classifier's neighbour indices (`classifier_neighbours` of `classifier_points`, exactly as torch used
    them). The largest classifier batch (4, 3, 2, 1) and then the finest coordinate grid (none, 1e-5 m,
    1e-4 m) that keep the file under 200 KB are used; JSON needs about 60 KB per classifier sample (points
    and indices). `batch` forces a batch size (then the file may be larger)."""
    # The option whose kNN groupings are farthest from a tie (on the 1e-5 m grid, 2 samples).
    options = fixture_inputs(data_root)
    gaps = [
        fixture_knn_gap(
            rounded(o, 1e-5), rounded(s, 1e-5), classifier_inputs(rounded(o, 1e-5), rounded(s, 1e-5), t, 2, 1e-5)
        )
        for o, s, t, _ in options
    ]
    obj, sup, tc, source = options[int(np.argmax(gaps))]
    pgraph = nets.ProposalGraph(nets.fold_all(proposal)).eval() if isinstance(proposal, nets.ProposalNet) else proposal
    cgraph = nets.ClassifierGraph(nets.fold_all(classifier)).eval()
    noise = np.random.default_rng(1).normal(size=(8, 3))
    noise[0] = 0.0
    for b in [batch] if batch else (4, 3, 2, 1):
        for step in (None, 1e-5, 1e-4):
            o, s, z = rounded(obj, step), rounded(sup, step), rounded(noise, 1e-4)
            cls = classifier_inputs(o, s, tc, b, step)
            with torch.no_grad():
                poses = pgraph(torch.from_numpy(o)[None], torch.from_numpy(s)[None], torch.from_numpy(z)).numpy()
                nb1, nb2 = nets.classifier_neighbours(torch.from_numpy(cls))
                logits = cgraph(torch.from_numpy(cls), nb1, nb2).numpy()[:, 0]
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
                "classifier_neighbours1": nb1.tolist(),
                "classifier_neighbours2": nb2.tolist(),
                "stable_logit": preprocess.json_floats(logits),
            }
            if batch or len(json.dumps(fixture, separators=(",", ":"))) < FIXTURE_LIMIT:
                return fixture
    return fixture


def load_checkpoint(path: str, model: str):
    """The network of a train.py checkpoint; a `classifier-finetune` one is BatchNorm-folded already."""
    state = torch.load(path, map_location="cpu", weights_only=False)
    if model == "proposal":
        net = nets.ProposalNet()
    elif state.get("info", {}).get("model") == "classifier-finetune":
        net = nets.fold_all(nets.ClassifierNet())
    else:
        net = nets.ClassifierNet()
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
        **(
            {"finetune": {k: info["args"].get(k) for k in ("init_onnx", "judged", "lr")}}
            if info.get("model") == "classifier-finetune"
            else {}
        ),
    }


def dataset_relpath(path: str) -> str:
    """The dataset folder relative to the checkout that holds it (the nearest folder above it with a
    Cargo.toml; another worktree's out/ counts as its own), else relative to this checkout."""
    here = os.path.abspath(path)
    while os.path.dirname(here) != here:
        here = os.path.dirname(here)
        if os.path.isfile(os.path.join(here, "Cargo.toml")):
            return os.path.relpath(path, here)
    return os.path.relpath(path, os.path.dirname(os.path.dirname(HERE)))


def export_all(
    proposal, classifier, out: str, p_state=None, c_state=None, data_root=None, fixture_batch=None, proposal_onnx=None
) -> dict:
    """Writes the two graphs, the manifest and the fixture into `out`. `proposal_onnx`: an exported proposal
    graph to reuse byte for byte (copied unless it already is out/placement-proposal.onnx) instead of
    exporting `proposal` again. `proposal` may be None with `proposal_onnx` (see the module docstring)."""
    if proposal is None and proposal_onnx is None:
        raise ValueError("export_all: give a proposal network, proposal_onnx, or both")
    os.makedirs(out, exist_ok=True)
    p_path, c_path = os.path.join(out, PROPOSAL_FILE), os.path.join(out, CLASSIFIER_FILE)
    if proposal_onnx is None:
        export_proposal(proposal, p_path)
    elif not (os.path.exists(p_path) and os.path.samefile(proposal_onnx, p_path)):
        shutil.copyfile(proposal_onnx, p_path)
    previous = previous_manifest(os.path.dirname(os.path.abspath(proposal_onnx))) if proposal is None else None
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
            "classifier": {
                "points": ["B", 2048, 4],
                "neighbours1": ["B", nets.CLS_SA1_PART * 2, nets.CLS_K],
                "neighbours2": ["B", nets.CLS_SA2_PART * 2, nets.CLS_K],
            },
        },
        "classifier_knn": {
            "k": nets.CLS_K,
            "neighbours1": "16 nearest of the 2048 rows to each SA1 centroid (rows 0..64, then 1024..1088)",
            "neighbours2": "16 nearest of the 128 SA1 centroids to each SA2 centroid (SA1 centroids 0..16, 64..80)",
            "rule": "f32 ((dx*dx + dy*dy) + dz*dz) of the xyz columns, ascending by (distance, index)",
        },
        "outputs": {"proposal": {"poses": ["N", 6]}, "classifier": {"stable_logit": ["B", 1]}},
        "ops": {"proposal": graph_ops(p_path), "classifier": graph_ops(c_path)},
        "training": {
            "dataset": info.get("dataset") and dataset_relpath(info["dataset"]),
            "generator_version": info.get("dataset_generator_version"),
            "seed": info.get("dataset_seed"),
            "dataset_items": info.get("dataset_items"),
            "validation": "train items with index % 10 == 9",
            "proposal": previous_proposal_training(previous, p_path) if proposal is None else training_summary(p_state),
            "classifier": training_summary(c_state),
        },
    }
    with open(os.path.join(out, "manifest.json"), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
        f.write("\n")
    reference = onnx_proposer(p_path) if proposal is None else proposal
    fixture = build_fixture(reference, classifier, data_root, fixture_batch)
    if proposal_onnx is not None and proposal is not None:
        check_proposal_file(p_path, fixture)
    with open(os.path.join(out, "placement-fixture.json"), "w", encoding="utf-8") as f:
        json.dump(fixture, f, separators=(",", ":"))
        f.write("\n")
    return manifest


def previous_manifest(out: str) -> dict | None:
    path = os.path.join(out, "manifest.json")
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def previous_proposal_training(previous: dict | None, p_path: str) -> dict:
    """The proposal's training record from the manifest that shipped the reused graph (same sha256)."""
    if previous is None:
        raise SystemExit(f"no manifest.json beside {p_path}: give --proposal CHECKPOINT to describe its training")
    shipped = previous.get("files", {}).get("proposal", {})
    if shipped.get("sha256") != file_info(p_path)["sha256"]:
        raise SystemExit(f"{p_path}: not the proposal graph manifest.json describes; give --proposal CHECKPOINT")
    return previous["training"]["proposal"]


def check_proposal_file(path: str, fixture: dict) -> None:
    """A reused proposal graph must reproduce the fixture's poses (i.e. come from the given checkpoint)."""
    import onnxruntime as ort

    feeds = {k: np.array(fixture[k], np.float32) for k in ("object_points", "support_points", "noise")}
    feeds["object_points"], feeds["support_points"] = feeds["object_points"][None], feeds["support_points"][None]
    got = ort.InferenceSession(path).run(None, feeds)[0]
    err = float(np.abs(got - np.array(fixture["poses"])).max())
    if err > 1e-4:
        raise SystemExit(f"{path}: poses differ from the --proposal checkpoint's by {err:.3g} (expected <= 1e-4)")


def main() -> int:
    p = argparse.ArgumentParser(description="Export the placement networks to ONNX (see the module docstring).")
    p.add_argument("--proposal", default=None, help="proposal checkpoint (optional with --proposal-onnx)")
    p.add_argument("--classifier", required=True)
    p.add_argument("--out", default="models")
    p.add_argument("--data", default=None, help="dataset for the fixture's clouds (default: the training dataset)")
    p.add_argument(
        "--fixture-batch", type=int, default=None, help="classifier samples in the fixture (default: fit 200 KB)"
    )
    p.add_argument(
        "--proposal-onnx", default=None, help="reuse this exported proposal graph (byte for byte) instead of exporting"
    )
    args = p.parse_args()
    if args.proposal is None and args.proposal_onnx is None:
        p.error("give --proposal CHECKPOINT, --proposal-onnx FILE, or both")
    proposal, p_state = load_checkpoint(args.proposal, "proposal") if args.proposal else (None, None)
    classifier, c_state = load_checkpoint(args.classifier, "classifier")
    data_root = args.data or (p_state or c_state).get("info", {}).get("dataset")
    manifest = export_all(
        proposal, classifier, args.out, p_state, c_state, data_root, args.fixture_batch, args.proposal_onnx
    )
    for key, f in manifest["files"].items():
        print(f"{key}: {os.path.join(args.out, f['path'])} {f['bytes']} bytes sha256 {f['sha256']}")
    size = os.path.getsize(os.path.join(args.out, "placement-fixture.json"))
    print(f"fixture: {os.path.join(args.out, 'placement-fixture.json')} {size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
