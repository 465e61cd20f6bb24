"""Writes tests/fixtures/preprocess.json, the fixture that both the Rust (`src/placement/preprocess.rs`)
and the Python (`tools/train/test_preprocess.py`) preprocessing are checked against.

Owns: the choice of fixture cases and the file format (placement contract, "tests/fixtures/preprocess.json").
Must not touch: the preprocessing itself (preprocess.py).

    python tools/train/make_fixtures.py [--dataset out/ds-train] [--out tests/fixtures/preprocess.json]

Cases: a seeded random 2048-point cloud quantised to 0.1 mm (many equal distances) -> 1024; two real
object views of the first train item concatenated (2048 points; seeded random stand-in when no dataset
is there) -> 1024; 150 points -> 200 (the repeat rule); 60 distinct points each present 5 times -> 200
(duplicates: the tie rule picks index 0 again once every distinct point is taken).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(REPO, "tools", "dataset"))
import preprocess  # noqa: E402
from load import Dataset  # noqa: E402


def real_view_pair(dataset: str | None) -> tuple[np.ndarray, str]:
    """Object views 0 and 1 of the first complete item of a dataset, or a seeded stand-in."""
    if dataset and os.path.isfile(os.path.join(dataset, "manifest.json")):
        ds = Dataset(dataset)
        entries = ds.items()
        if entries:
            item = ds.load_item(entries[0]["name"])
            return item.views("object", [0, 1]), f"dataset-{entries[0]['name']}-object-views-0-1"
    rng = np.random.default_rng(7)
    blob = rng.normal(scale=[0.05, 0.01, 0.004], size=(2048, 3)) + [0.0, 0.0, 0.01]
    return blob.astype(np.float32), "seeded-random-blob-2048"


def cases(dataset: str | None) -> list:
    rng = np.random.default_rng(20240611)
    out = []
    quantised = np.round(rng.uniform(-0.08, 0.08, size=(2048, 3)) / 1e-4) * 1e-4
    out.append(("random-quantised-2048-to-1024", quantised.astype(np.float32), 1024))
    real, name = real_view_pair(dataset)
    out.append((name, real, 1024))
    out.append(("repeat-150-to-200", rng.normal(scale=0.03, size=(150, 3)).astype(np.float32), 200))
    lattice = np.stack(np.meshgrid(np.arange(5), np.arange(4), np.arange(3), indexing="ij"), -1).reshape(-1, 3) * 0.01
    dup = np.repeat(lattice, 5, axis=0)[rng.permutation(300)]
    out.append(("duplicates-300-to-200", dup.astype(np.float32), 200))
    return out


def build(dataset: str | None) -> dict:
    clouds = []
    for name, points, n in cases(dataset):
        pts = preprocess.json_floats(points)
        arr = np.array(pts, dtype=np.float64).astype(np.float32)
        idx = preprocess.fps_indices(arr, n)
        centre = preprocess.centre_offset(arr[idx])
        clouds.append(
            {"name": name, "points": pts, "n": n, "fps_indices": idx.tolist(), "centre": [float(c) for c in centre]}
        )
    return {
        "format": "regrasp-preprocess-fixture",
        "version": 1,
        "rule": "FPS from index 0, f32 squared distances dx*dx+dy*dy+dz*dz left to right, lowest index on "
        "ties, repeat the FPS order when N < n; centre = (mean x, mean y, min z) of the n resampled points (f64)",
        "clouds": clouds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset", default=os.path.join(REPO, "out", "ds-train"))
    parser.add_argument("--out", default=os.path.join(REPO, "tests", "fixtures", "preprocess.json"))
    args = parser.parse_args()
    fixture = build(args.dataset)
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as f:
        json.dump(fixture, f, separators=(",", ":"))
        f.write("\n")
    names = ", ".join(c["name"] for c in fixture["clouds"])
    print(f"wrote {args.out} ({os.path.getsize(args.out)} bytes): {names}")


if __name__ == "__main__":
    main()
