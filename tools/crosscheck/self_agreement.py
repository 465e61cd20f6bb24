#!/usr/bin/env python3
"""How often does a judge agree with *itself* when a pose moves by less than any sensor can see?

The cross-check (`crosscheck.py`) measures PyBullet vs the Rust judge. This script measures the
ceiling of that number: it takes the poses of a finished cross-check run, moves every pose by a
rigid perturbation of `--shift` metres (uniform direction) and `--angle-deg` degrees (uniform axis
through the object's centre of mass), judges the moved poses again in PyBullet and in `regrasp
judge`, and reports, per engine, the agreement of the original verdict with the moved one. A pose
whose verdict flips under a 0.5 mm / 0.5 deg move is on a knife edge: no second engine can be
expected to agree on it more often than the first agrees with itself.

Usage:
    tools/crosscheck/.venv/bin/python tools/crosscheck/self_agreement.py \
        --run out/crosscheck/test-symmetric --shift 0.0005 --angle-deg 0.5 --seed 0

Writes `self_agreement.json` and `self_agreement.md` into the run folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import crosscheck as cc


def nudge_pose(rng: np.random.Generator, pose: np.ndarray, com_in_object: np.ndarray, shift: float, angle_deg: float):
    """The pose moved by exactly `shift` m in a uniform direction and rotated by exactly
    `angle_deg` about a uniform axis through the object's centre of mass."""
    axis = rng.standard_normal(3)
    r = cc.axis_angle_matrix(axis, math.radians(angle_deg))
    direction = rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    com = pose[:3, :3] @ com_in_object + pose[:3, 3]
    out = np.eye(4)
    out[:3, :3] = r @ pose[:3, :3]
    out[:3, 3] = r @ (pose[:3, 3] - com) + com + shift * direction
    return out


def agreement(a: Sequence[bool], b: Sequence[bool]) -> dict[str, Any]:
    """Agreement, Cohen's kappa and the Wilson 95 % interval of two label lists."""
    stats = cc.agreement_stats(cc.confusion(a, b))
    k = sum(x == y for x, y in zip(a, b, strict=True))
    stats["ci95"] = cc.wilson_interval(k, len(a))
    return stats


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, help="a finished crosscheck.py --out folder")
    p.add_argument("--shift", type=float, default=0.0005, help="translation of every pose, m")
    p.add_argument("--angle-deg", type=float, default=0.5, help="rotation of every pose, degrees")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--regrasp", default=str(cc.REPO_ROOT / "target" / "release" / "regrasp"))
    args = p.parse_args(argv)
    run = Path(args.run)
    results_path = run / "results.json"
    try:
        results = json.loads(results_path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise cc.CrosscheckError(f"cannot read {results_path}: {err} (run crosscheck.py --out {run} first)") from err
    meta = results["meta"]
    settings = cc.JudgeSettings(**meta["settings"])
    poses = results["poses"]
    rng = np.random.default_rng(args.seed)
    moved: list[list[float]] = []
    for c in poses:
        obj = cc._asset(c["object"], settings)
        t = nudge_pose(rng, cc.pose_from_list(c["pose"]), np.asarray(obj.center_of_mass), args.shift, args.angle_deg)
        moved.append(cc.pose_to_list(t))

    t0 = time.time()
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(args.jobs) as pool:
        pb_moved = pool.map(
            cc._judge_star, [(c["support"], c["object"], m, settings) for c, m in zip(poses, moved)], chunksize=1
        )
    print(f"judged {len(poses)} moved poses in PyBullet in {time.time() - t0:.1f} s", file=sys.stderr)

    groups: dict[tuple[str, str], list[int]] = defaultdict(list)
    for i, c in enumerate(poses):
        groups[(c["support"], c["object"])].append(i)
    rust_moved: list[dict[str, Any] | None] = [None] * len(poses)
    for gi, ((s, o), idx) in enumerate(sorted(groups.items())):
        vs = cc.run_rust_judge(
            args.regrasp,
            s,
            o,
            [moved[i] for i in idx],
            run / "self_agreement" / f"group_{gi:03d}",
            meta["trials"],
            0,
            None,
            [],
        )
        for i, v in zip(idx, vs, strict=True):
            rust_moved[i] = v

    pb0 = [c["pybullet"]["stable"] for c in poses]
    rs0 = [c["rust"]["stable"] for c in poses]
    pb1 = [v["stable"] for v in pb_moved]
    rs1 = [v["stable"] for v in rust_moved]  # type: ignore[index]
    rows = {
        "pybullet_vs_pybullet_moved": agreement(pb0, pb1),
        "rust_vs_rust_moved": agreement(rs0, rs1),
        "pybullet_vs_rust": agreement(pb0, rs0),
        "pybullet_moved_vs_rust_moved": agreement(pb1, rs1),
    }
    # The poses both engines call robustly (neither flips under the move): where the cross-engine
    # agreement is a statement about the engines, not about knife edges.
    firm = [i for i in range(len(poses)) if pb0[i] == pb1[i] and rs0[i] == rs1[i]]
    rows["pybullet_vs_rust_on_firm_poses"] = agreement([pb0[i] for i in firm], [rs0[i] for i in firm])
    by_pair: dict[str, dict[str, float]] = {}
    for pair in sorted({c["pair"] for c in poses}, key=cc._pair_order):
        idx = [i for i, c in enumerate(poses) if c["pair"] == pair]
        by_pair[pair] = {
            "n": len(idx),
            "pybullet_self": float(np.mean([pb0[i] == pb1[i] for i in idx])),
            "rust_self": float(np.mean([rs0[i] == rs1[i] for i in idx])),
            "cross": float(np.mean([pb0[i] == rs0[i] for i in idx])),
        }
    out = {
        "command": " ".join(["self_agreement.py"] + list(argv if argv is not None else sys.argv[1:])),
        "run": str(run),
        "run_command": meta["command"],
        "shift_m": args.shift,
        "angle_deg": args.angle_deg,
        "seed": args.seed,
        "n": len(poses),
        "firm": len(firm),
        "agreement": rows,
        "by_pair": by_pair,
    }
    (run / "self_agreement.json").write_text(json.dumps(out, indent=1))
    report = markdown(out)
    (run / "self_agreement.md").write_text(report)
    print(report)
    return 0


def markdown(out: dict[str, Any]) -> str:
    """The report: one row per comparison, one per pair."""
    lines = [
        f"# Judge self-agreement under a {out['shift_m'] * 1000:.2g} mm / {out['angle_deg']:.2g} deg move",
        "",
        f"Run `{out['run']}` ({out['n']} poses; made by `{out['run_command']}`). Command: `{out['command']}`.",
        "",
        "| comparison | n | agreement | 95 % CI | kappa |",
        "|---|---|---|---|---|",
    ]
    for name, s in out["agreement"].items():
        lo, hi = s["ci95"]
        lines.append(
            f"| {name.replace('_', ' ')} | {s['n']} | {100 * s['agreement']:.1f} % | "
            f"{100 * lo:.1f}–{100 * hi:.1f} % | {'–' if s['kappa'] is None else format(s['kappa'], '.3f')} |"
        )
    lines += ["", "| pair | n | PyBullet self | Rust self | PyBullet vs Rust |", "|---|---|---|---|---|"]
    for pair, r in out["by_pair"].items():
        lines.append(
            f"| {pair} | {r['n']} | {100 * r['pybullet_self']:.1f} % | {100 * r['rust_self']:.1f} % | "
            f"{100 * r['cross']:.1f} % |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    try:
        sys.exit(main())
    except cc.CrosscheckError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
