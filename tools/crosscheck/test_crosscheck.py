"""Tests of the pure parts of the cross-check and a small PyBullet smoke test.

Run: tools/crosscheck/.venv/bin/python -m pytest tools/crosscheck -q
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import crosscheck as cc

BOX_FACES = [
    (1, 3, 2), (2, 3, 4), (5, 6, 7), (6, 8, 7), (1, 2, 5), (2, 6, 5),
    (3, 7, 4), (4, 7, 8), (1, 5, 3), (3, 5, 7), (2, 4, 6), (4, 8, 6),
]  # fmt: skip


def write_box_obj(path: Path, lo, hi) -> None:
    """An axis-aligned box from corner lo to corner hi, every triangle wound outwards."""
    path.parent.mkdir(parents=True, exist_ok=True)
    v = [np.array([x, y, z]) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    centre = (np.array(lo) + np.array(hi)) / 2
    with path.open("w") as f:
        for p in v:
            f.write(f"v {p[0]} {p[1]} {p[2]}\n")
        for a, b, c in BOX_FACES:
            n = np.cross(v[b - 1] - v[a - 1], v[c - 1] - v[a - 1])
            if np.dot(n, v[a - 1] - centre) < 0:
                b, c = c, b
            f.write(f"f {a} {b} {c}\n")


def make_box_shape(root: Path, name: str, size, density: float = 500.0) -> Path:
    """A shape folder as `regrasp shapes export` writes: bottom at z = 0, centred on the z axis."""
    d = root / name
    lo = (-size[0] / 2, -size[1] / 2, 0.0)
    hi = (size[0] / 2, size[1] / 2, size[2])
    write_box_obj(d / "mesh.obj", lo, hi)
    write_box_obj(d / "parts" / "part_000.obj", lo, hi)
    (d / "shape.json").write_text(json.dumps({"name": name, "category": "box", "density": density}))
    return d


# ------------------------------------------------------------------------------------------
# Pose generation
# ------------------------------------------------------------------------------------------


def test_random_poses_are_deterministic_rigid_and_in_the_paper_box():
    z_top = 0.1
    a = [cc.random_pose(cc.pose_rng(7, 2, i), z_top) for i in range(200)]
    b = [cc.random_pose(cc.pose_rng(7, 2, i), z_top) for i in range(200)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    other = cc.random_pose(cc.pose_rng(8, 2, 0), z_top)
    assert not np.array_equal(a[0], other)
    for t in a:
        assert cc.is_rigid(t)
        assert abs(t[0, 3]) <= 0.05 and abs(t[1, 3]) <= 0.05
        assert z_top <= t[2, 3] <= z_top + 0.02


def test_uniform_rotation_is_not_biased():
    rng = np.random.default_rng(1)
    zs = np.array([cc.uniform_rotation(rng)[:, 2] for _ in range(4000)])
    # The image of the z axis is uniform on the sphere: mean ~ 0, E[z^2] = 1/3 per component.
    assert np.all(np.abs(zs.mean(axis=0)) < 0.05)
    assert np.all(np.abs((zs**2).mean(axis=0) - 1 / 3) < 0.03)


def test_quaternion_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(100):
        r = cc.uniform_rotation(rng)
        assert np.allclose(cc.quat_to_matrix(cc.matrix_to_quat(r)), r, atol=1e-10)


def test_perturbation_stays_rigid_and_small(tmp_path):
    obj = cc.load_shape_dir(make_box_shape(tmp_path, "o", (0.1, 0.04, 0.02)))
    base = cc.make_pose(cc.uniform_rotation(np.random.default_rng(0)), [0.01, 0.02, 0.1])
    for i in range(50):
        t = cc.perturb_pose(cc.pose_rng(0, 0, i), base, obj, 15.0, 0.01)
        assert cc.is_rigid(t)
        assert cc.rotation_angle_deg(base[:3, :3].T @ t[:3, :3]) <= 15.0 + 1e-9
        assert 0.0 < cc.rotation_angle_deg(base[:3, :3].T @ t[:3, :3])


def test_is_rigid_rejects_bad_matrices():
    t = np.eye(4)
    assert cc.is_rigid(t)
    s = t.copy()
    s[0, 0] = 2.0
    assert not cc.is_rigid(s)
    n = t.copy()
    n[1, 3] = math.nan
    assert not cc.is_rigid(n)
    m = t.copy()
    m[2, 2] = -1.0  # a reflection
    assert not cc.is_rigid(m)


def test_kind_counts_and_job_plan_are_deterministic():
    assert cc.kind_counts(10, [0.3, 0.4, 0.3]) == [3, 4, 3, 0, 0]
    assert sum(cc.kind_counts(7, [1, 1, 1])) == 7
    assert cc.kind_counts(20, [0.3, 0.2, 0.15, 0.2, 0.15]) == [6, 4, 3, 4, 3]
    with pytest.raises(cc.CrosscheckError, match="three or five"):
        cc.kind_counts(10, [1, 1, 1, 1])
    inst = {"bowl": ["b0", "b1"], "fork": ["f0", "f1", "f2"]}
    a = cc.plan_pose_jobs([("bowl", "fork")], inst, 20, [0.3, 0.4, 0.3], 5, 4)
    b = cc.plan_pose_jobs([("bowl", "fork")], inst, 20, [0.3, 0.4, 0.3], 5, 4)
    assert a == b
    assert len({(j.support_dir, j.object_dir) for j in a}) == 4
    assert [j.kind for j in a].count("dropped") == 8 and len(a) == 14
    perturbed = sorted(i for j in a for i in j.perturb_indices)
    assert perturbed == list(range(14, 20))
    # Five weights: the Rust-dropped kinds take the indices after the PyBullet-dropped ones, and each
    # perturbed pose hangs off a drop of its own generator.
    c = cc.plan_pose_jobs([("bowl", "fork")], inst, 20, [0.3, 0.2, 0.15, 0.2, 0.15], 5, 4)
    kinds = {j.pose_index: j.kind for j in c}
    assert [kinds[i] for i in range(6)] == ["random"] * 6
    assert [kinds[i] for i in range(6, 10)] == ["dropped"] * 4
    assert [kinds[i] for i in range(13, 17)] == ["dropped_rust"] * 4
    assert sorted(i for j in c if j.kind == "dropped" for i in j.perturb_indices) == [10, 11, 12]
    assert sorted(i for j in c if j.kind == "dropped_rust" for i in j.perturb_indices) == [17, 18, 19]
    # Only Rust-perturbed poses: each job makes its own drop.
    d = cc.plan_pose_jobs([("bowl", "fork")], inst, 4, [0, 0, 0, 0, 1], 5, 4)
    assert [j.kind for j in d] == ["perturbed_rust"] * 4


# ------------------------------------------------------------------------------------------
# Statistics
# ------------------------------------------------------------------------------------------


def test_agreement_and_kappa_on_a_known_matrix():
    # Classic example: 20 yes-yes, 5 yes-no, 10 no-yes, 15 no-no.
    st = cc.agreement_stats([[20, 5], [10, 15]])
    assert st["n"] == 50
    assert st["agreement"] == pytest.approx(0.7)
    # pe = 0.5*0.6 + 0.5*0.4 = 0.5, kappa = (0.7 - 0.5) / 0.5 = 0.4
    assert st["kappa"] == pytest.approx(0.4)
    assert st["stable_fraction_a"] == pytest.approx(0.5)
    assert st["stable_fraction_b"] == pytest.approx(0.6)


def test_kappa_undefined_when_both_judges_are_constant():
    st = cc.agreement_stats([[0, 0], [0, 12]])
    assert st["agreement"] == 1.0 and st["kappa"] is None


def test_confusion_counts_rows_first_judge():
    assert cc.confusion([True, True, False, False, True], [True, False, True, False, True]) == [[2, 1], [1, 1]]


def test_wilson_interval_brackets_the_proportion():
    lo, hi = cc.wilson_interval(95, 100)
    assert lo < 0.95 < hi and hi < 1.0 and lo > 0.88


# ------------------------------------------------------------------------------------------
# Parsing
# ------------------------------------------------------------------------------------------


def test_parse_verdict_lines():
    pose = list(np.eye(4).reshape(16))
    text = "\n".join(
        [
            "judging 2 poses",
            json.dumps(
                {"stable": True, "object_motion": {"translation": 0.001}, "reason": "stable", "settled_pose": pose}
            ),
            json.dumps({"stable": False, "reason": {"object_moved": {"translation": 0.2}}, "settled_pose": pose}),
        ]
    )
    v = cc.parse_verdict_lines(text, 2)
    assert [x["stable"] for x in v] == [True, False]
    assert v[0]["reason"] == "stable" and v[1]["reason"] == "object_moved"
    assert v[0]["settled_pose"] == [float(x) for x in pose]


def test_parse_verdict_lines_rejects_wrong_count_and_non_bool():
    with pytest.raises(cc.CrosscheckError, match="expected 2"):
        cc.parse_verdict_lines(json.dumps({"stable": True}), 2)
    with pytest.raises(cc.CrosscheckError, match="stable"):
        cc.parse_verdict_lines(json.dumps({"stable": "yes"}), 1)


def test_read_obj_and_mass_properties_of_a_box(tmp_path):
    d = make_box_shape(tmp_path, "b", (0.1, 0.06, 0.02), density=800.0)
    a = cc.load_shape_dir(d)
    vol = 0.1 * 0.06 * 0.02
    assert a.mass == pytest.approx(800.0 * vol)
    assert np.allclose(a.center_of_mass, [0, 0, 0.01])
    m = a.mass
    expect = np.diag([m * (0.06**2 + 0.02**2) / 12, m * (0.1**2 + 0.02**2) / 12, m * (0.1**2 + 0.06**2) / 12])
    assert np.allclose(a.inertia, expect, rtol=1e-9, atol=1e-15)
    assert a.z_max == pytest.approx(0.02)


def test_bad_obj_is_an_error(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("v 0 0 zero\n")
    with pytest.raises(cc.CrosscheckError, match="bad vertex"):
        cc.read_obj(p)


# ------------------------------------------------------------------------------------------
# PyBullet smoke test
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def slab_and_box(tmp_path_factory):
    root = tmp_path_factory.mktemp("shapes")
    slab = cc.load_shape_dir(make_box_shape(root, "slab", (0.3, 0.3, 0.02), density=500.0))
    box = cc.load_shape_dir(make_box_shape(root, "box", (0.08, 0.08, 0.04), density=500.0))
    return slab, box


def test_box_resting_flat_is_stable(slab_and_box):
    slab, box = slab_and_box
    pose = cc.make_pose(np.eye(3), [0.0, 0.0, slab.z_max])
    v = cc.judge_pose_pybullet(slab, box, pose, cc.JudgeSettings())
    assert v["stable"], v
    assert v["object_translation"] < 0.015  # the 1 cm drop, nothing more
    settled = cc.pose_from_list(v["settled_pose"])
    assert cc.is_rigid(settled, tol=1e-5)
    assert settled[2, 3] == pytest.approx(slab.z_max, abs=0.003)


def test_box_on_its_edge_falls(slab_and_box):
    slab, box = slab_and_box
    r = cc.axis_angle_matrix([1, 0, 0], math.radians(40))
    lowest = float((box.vertices @ r.T)[:, 2].min())
    pose = cc.make_pose(r, [0.0, 0.0, slab.z_max - lowest])
    v = cc.judge_pose_pybullet(slab, box, pose, cc.JudgeSettings())
    assert not v["stable"], v
    assert v["reason"] == "object_moved"


def test_deep_penetration_is_rejected(slab_and_box):
    slab, box = slab_and_box
    pose = cc.make_pose(np.eye(3), [0.0, 0.0, slab.z_max - 0.02])
    v = cc.judge_pose_pybullet(slab, box, pose, cc.JudgeSettings(penetration_check="before"))
    assert not v["stable"] and v["reason"] == "penetration"
    assert v["penetration_depth"] == pytest.approx(0.01, abs=0.002)
    # The paper's order (one 40-substep step first) pushes the box out instead; it still fails.
    v = cc.judge_pose_pybullet(slab, box, pose, cc.JudgeSettings(penetration_check="after"))
    assert not v["stable"]


def test_drop_settles_on_the_support(slab_and_box):
    slab, box = slab_and_box
    r = cc.uniform_rotation(np.random.default_rng(4))
    pose = cc.drop_pose_pybullet(slab, box, r, [0.0, 0.0], 0.01, cc.JudgeSettings(), horizon=2.0)
    assert cc.is_rigid(pose, tol=1e-5)
    lowest = float((box.vertices @ pose[:3, :3].T + pose[:3, 3])[:, 2].min())
    assert lowest == pytest.approx(slab.z_max, abs=0.003)


# ------------------------------------------------------------------------------------------
# The driver, end to end, against a stand-in for the regrasp binary
# ------------------------------------------------------------------------------------------

FAKE_REGRASP = r'''#!{python}
"""Stand-in for `regrasp` (standard library only, so it starts fast): `shapes export` writes box
shapes, `judge` calls every pose stable whose z translation is below 0.1 m."""
import json, sys
from pathlib import Path
FACES = {faces!r}
def box(path, sx, sy, sz):
    path.parent.mkdir(parents=True, exist_ok=True)
    v = [(x, y, z) for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2) for z in (0.0, sz)]
    lines = ["v %r %r %r" % p for p in v]
    for a, b, c in FACES:
        pa, pb, pc = v[a - 1], v[b - 1], v[c - 1]
        u = [pb[i] - pa[i] for i in range(3)]
        w = [pc[i] - pa[i] for i in range(3)]
        n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
        if n[0] * pa[0] + n[1] * pa[1] + n[2] * (pa[2] - sz / 2) < 0:
            b, c = c, b
        lines.append("f %d %d %d" % (a, b, c))
    path.write_text("\n".join(lines) + "\n")
args = sys.argv[1:]
def opt(name):
    return args[args.index(name) + 1]
if args[:2] == ["shapes", "export"]:
    out = Path(opt("--out"))
    size = (0.3, 0.3, 0.02) if opt("--category") in ("box", "bowl", "mug") else (0.08, 0.03, 0.02)
    for i in range(2):
        d = out / ("%s-%d" % (opt("--category"), i))
        box(d / "mesh.obj", *size)
        box(d / "parts" / "part_000.obj", *size)
        (d / "shape.json").write_text(json.dumps({{"density": 500.0}}))
elif args[0] == "judge":
    poses = json.loads(Path(opt("--poses")).read_text())
    print("some log line")
    for p in poses:
        ok = p[11] < 0.1
        print(json.dumps({{"stable": ok, "reason": {{"kind": "settled" if ok else "object_moved"}},
                          "settled_object_in_support": p}}))
else:
    sys.exit(3)
'''


def test_main_end_to_end_with_a_stand_in_binary(tmp_path):
    import sys

    fake = tmp_path / "regrasp"
    fake.write_text(FAKE_REGRASP.format(python=sys.executable, faces=BOX_FACES))
    fake.chmod(0o755)
    out = tmp_path / "out"
    rc = cc.main(
        ["--regrasp", str(fake), "--pairs", "box-hammer", "--poses-per-pair", "6", "--jobs", "2",
         "--out", str(out), "--horizon", "1.0", "--max-combos", "1"]
    )  # fmt: skip
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    assert res["summary"]["overall"]["n"] == 6
    kinds = [p["kind"] for p in res["poses"]]
    assert {k: kinds.count(k) for k in cc.POSE_KINDS} == {
        "random": 2, "dropped": 1, "perturbed": 1, "dropped_rust": 1, "perturbed_rust": 1
    }  # fmt: skip
    # The Rust-dropped pose is what the (stand-in) judge returned for the drop start: the stand-in
    # echoes the start, its lowest point at the support's top (the judge adds the 1 cm lift).
    starts = json.loads((out / "rust_drops" / "group_000" / "poses.json").read_text())
    assert len(starts) == 1
    by_kind = {p["kind"]: p for p in res["poses"]}
    assert by_kind["dropped_rust"]["pose"] == pytest.approx(starts[0])
    obj = cc.load_shape_dir(Path(by_kind["dropped_rust"]["object"]))
    t = cc.pose_from_list(starts[0])
    assert float((obj.vertices @ t[:3, :3].T + t[:3, 3])[:, 2].min()) == pytest.approx(0.02)
    moved = cc.pose_from_list(by_kind["perturbed_rust"]["pose"])
    assert 0.0 < cc.rotation_angle_deg(t[:3, :3].T @ moved[:3, :3]) <= 15.0 + 1e-9
    assert "dropped_rust" in res["summary"]["per_kind"] and "Rust drops" in res["summary"]["per_generator"]
    assert "| dropped_rust |" in (out / "report.md").read_text()
    for p in res["poses"]:
        assert cc.is_rigid(cc.pose_from_list(p["pose"]), tol=1e-5)
        assert p["rust"]["reason"] in ("settled", "object_moved")
    assert (out / "report.md").read_text().startswith("# PyBullet cross-check")
    assert all("release_clearance" in p["pybullet"] for p in res["poses"])
    # Only the Rust side again (for tuning): same poses, same summary.
    assert cc.main(["--regrasp", str(fake), "--pairs", "box-hammer", "--out", str(out), "--horizon", "1.0",
                    "--reuse-pybullet"]) == 0  # fmt: skip
    again = json.loads((out / "results.json").read_text())
    assert again["summary"] == res["summary"]
    with pytest.raises(cc.CrosscheckError, match="horizon"):
        cc.main(["--regrasp", str(fake), "--pairs", "box-hammer", "--out", str(out), "--reuse-pybullet"])
    # Same seed, same poses (the drops are deterministic too).
    rc = cc.main(
        ["--regrasp", str(fake), "--pairs", "box-hammer", "--poses-per-pair", "6", "--jobs", "1",
         "--out", str(tmp_path / "out2"), "--horizon", "1.0", "--max-combos", "1"]
    )  # fmt: skip
    res2 = json.loads((tmp_path / "out2" / "results.json").read_text())
    assert [p["pose"] for p in res2["poses"]] == [p["pose"] for p in res["poses"]]
    # The earlier mix (three weights) makes no Rust-dropped pose.
    rc = cc.main(
        ["--regrasp", str(fake), "--pairs", "box-hammer", "--poses-per-pair", "4", "--jobs", "1", "--mix", "1,0,0",
         "--out", str(tmp_path / "out3"), "--horizon", "1.0", "--max-combos", "1"]
    )  # fmt: skip
    res3 = json.loads((tmp_path / "out3" / "results.json").read_text())
    assert [p["kind"] for p in res3["poses"]] == ["random"] * 4


def test_rust_drops_take_the_first_settled_attempt(tmp_path):
    import argparse
    import sys

    fake = tmp_path / "regrasp"
    # A stand-in judge that echoes each start and calls it settled only when its x is positive.
    fake.write_text(
        f"#!{sys.executable}\n"
        "import json, sys\n"
        "from pathlib import Path\n"
        "a = sys.argv[1:]\n"
        "poses = json.loads(Path(a[a.index('--poses') + 1]).read_text())\n"
        "for p in poses:\n"
        "    k = 'settled' if p[3] > 0 else 'object_moved'\n"
        "    print(json.dumps({'stable': k == 'settled', 'reason': {'kind': k}, 'settled_object_in_support': p}))\n"
    )
    fake.chmod(0o755)
    sup = make_box_shape(tmp_path, "slab", (0.3, 0.3, 0.02))
    obj = make_box_shape(tmp_path, "bar", (0.08, 0.03, 0.02))
    jobs = [cc.PoseJob(0, i, "dropped_rust", str(sup), str(obj)) for i in range(8)]
    args = argparse.Namespace(
        seed=3, drop_attempts=3, regrasp=str(fake), jobs=1, judge_seed=0, judge_settings=None, judge_arg=[],
        perturb_deg=15.0, perturb_shift=0.01, drop_horizon=2.0,
    )  # fmt: skip
    made = cc.make_rust_dropped_candidates(jobs, [("box", "hammer")], args, cc.JudgeSettings(), tmp_path / "w")
    starts = json.loads((tmp_path / "w" / "group_000" / "poses.json").read_text())
    assert len(starts) == 24  # one call, every attempt of every pose
    for k, c in enumerate(made):
        tries = starts[3 * k : 3 * k + 3]
        settled = [s for s in tries if s[3] > 0]
        assert c.pose == (settled[0] if settled else tries[-1])
    again = cc.make_rust_dropped_candidates(jobs, [("box", "hammer")], args, cc.JudgeSettings(), tmp_path / "w2")
    assert [c.pose for c in again] == [c.pose for c in made]


def test_per_part_densities_move_the_centre_of_mass(tmp_path):
    d = tmp_path / "hammer"
    write_box_obj(d / "mesh.obj", (-0.1, -0.01, 0), (0.1, 0.01, 0.02))
    write_box_obj(d / "parts" / "part_000.obj", (-0.1, -0.01, 0), (0.0, 0.01, 0.02))
    write_box_obj(d / "parts" / "part_001.obj", (0.0, -0.01, 0), (0.1, 0.01, 0.02))
    parts = [{"file": "parts/part_000.obj", "density": 1000.0}, {"file": "parts/part_001.obj", "density": 3000.0}]
    (d / "shape.json").write_text(json.dumps({"density": 1000.0, "parts": parts}))
    a = cc.load_shape_dir(d)
    assert a.mass == pytest.approx(4000.0 * 0.1 * 0.02 * 0.02)
    # Masses 1:3 at x = -0.05 and +0.05: the centre of mass is at x = +0.025.
    assert a.center_of_mass[0] == pytest.approx(0.025)
    (d / "shape.json").write_text(json.dumps({"parts": parts[:1]}))
    with pytest.raises(cc.CrosscheckError, match="entries in parts"):
        cc.load_shape_dir(d)


def test_bare_table_support(slab_and_box):
    _, box = slab_and_box
    v = cc.judge_pose_pybullet(None, box, np.eye(4), cc.JudgeSettings())
    assert v["stable"] and v["support_translation"] == 0.0
    assert cc.pose_from_list(v["settled_pose"])[2, 3] == pytest.approx(0.0, abs=0.003)


def test_rpy_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(50):
        r = cc.uniform_rotation(rng)
        roll, pitch, yaw = cc.matrix_to_rpy(r)
        back = (
            cc.axis_angle_matrix([0, 0, 1], yaw)
            @ cc.axis_angle_matrix([0, 1, 0], pitch)
            @ cc.axis_angle_matrix([1, 0, 0], roll)
        )
        assert np.allclose(back, r, atol=1e-9)


def test_bodies_keep_all_parts_and_mass_properties(tmp_path):
    # 20 small cubes in a row: more than PyBullet's 16-shape limit of createCollisionShapeArray.
    d = tmp_path / "bar"
    write_box_obj(d / "mesh.obj", (0, -0.01, 0), (0.2, 0.01, 0.02))
    for i in range(20):
        write_box_obj(d / "parts" / f"part_{i:03d}.obj", (0.01 * i, -0.01, 0), (0.01 * (i + 1), 0.01, 0.02))
    densities = [1000.0] * 10 + [3000.0] * 10
    (d / "shape.json").write_text(json.dumps({"density": 1000.0, "part_densities": densities}))
    a = cc.load_shape_dir(d)
    w = cc.World(cc.JudgeSettings())
    rot = cc.axis_angle_matrix([0.3, 1, 0.2], 0.7)
    link = cc.make_pose(rot, [0.1, 0.2, 0.5])
    b = w.add_body(a, link, 0.7)
    assert len(w.pb.getCollisionShapeData(b, -1, physicsClientId=w.c)) == 20
    assert np.allclose(w.pose(b), link, atol=1e-6)
    # Every part collides: a probe sphere 5 mm above the far end (the 20th part) is 5 mm away.
    b2 = w.add_body(a, np.eye(4), 0.7)
    sphere = w.pb.createCollisionShape(w.pb.GEOM_SPHERE, radius=0.005, physicsClientId=w.c)
    probe = w.pb.createMultiBody(0, sphere, basePosition=[0.195, 0, 0.03], physicsClientId=w.c)
    assert w.closest_distance(probe, b2) == pytest.approx(0.005, abs=0.002)
    info = w.pb.getDynamicsInfo(b, -1, physicsClientId=w.c)
    assert info[0] == pytest.approx(a.mass)
    assert np.allclose(w.com(b), rot @ np.asarray(a.center_of_mass) + link[:3, 3], atol=1e-6)
    assert a.center_of_mass[0] == pytest.approx(0.125)  # masses 1:3 at x = 0.05 and 0.15


def test_drop_settings_lift_the_drift_limits_and_keep_the_rest(tmp_path):
    import tomllib

    user = tmp_path / "judge.toml"
    user.write_text(
        'horizon = 3.0\nobject_max_translation = 0.03\nfriction_object = 0.5\nfriction_combine = "multiply"\n'
    )
    raw = tomllib.loads(cc.drop_settings_toml(str(user), 0.5))
    assert raw["friction_object"] == 0.5 and raw["friction_combine"] == "multiply"
    assert raw["object_max_translation"] == 1.0 and raw["object_max_rotation_deg"] == 180.0
    assert raw["horizon"] == 0.5 and raw["rocking_window"] == 0.5
    assert tomllib.loads(cc.drop_settings_toml(None, 2.0))["rocking_window"] == 1.0


def test_nudge_pose_moves_exactly_the_asked_amount():
    import self_agreement as sa

    rng = np.random.default_rng(3)
    pose = cc.make_pose(cc.uniform_rotation(rng), [0.01, -0.02, 0.05])
    com = np.array([0.02, 0.0, 0.01])
    moved = sa.nudge_pose(rng, pose, com, 0.0005, 0.5)
    assert cc.is_rigid(moved)
    assert cc.rotation_angle_deg(moved[:3, :3] @ pose[:3, :3].T) == pytest.approx(0.5, abs=1e-9)
    com_before = pose[:3, :3] @ com + pose[:3, 3]
    com_after = moved[:3, :3] @ com + moved[:3, 3]
    assert np.linalg.norm(com_after - com_before) == pytest.approx(0.0005, abs=1e-12)
