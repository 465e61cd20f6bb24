//! The front door: `regrasp demo` runs the paper's Figure 1 on the embedded scene (the spoon held
//! by its bowl, to be taken by the handle), verifies the plan in physics and writes files a
//! viewer can open.

use std::process::Command;

#[test]
fn demo_plans_the_regrasp_verifies_it_in_physics_and_writes_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_regrasp"))
        .args(["demo", "--trials", "1", "--seed", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // At least the one place the in-hand start forces, each placement judged in physics.
    let steps = stdout.lines().filter(|l| l.contains(" → on the ")).count();
    assert!(steps >= 1, "{stdout}");
    assert!(stdout.contains("1. place from the hand: the spoon"), "{stdout}");
    // Executed in physics on the true meshes (seed 0 is deterministic): verified.
    assert!(stdout.contains("verified: the spoon is held by the handle"), "{stdout}");
    for file in [
        "scene/mug.obj",
        "scene/spoon.obj",
        "mug_cloud.ply",
        "spoon_cloud.ply",
        "views/front/depth.png",
        "arrangements/step_1/spoon.obj",
        "arrangements/step_1/mug_cloud.ply",
        "verification.json",
    ] {
        let path = dir.path().join(file);
        assert!(
            path.metadata().map(|m| m.len() > 100).unwrap_or(false),
            "{} missing or empty",
            path.display()
        );
    }
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("plan.json")).unwrap()).unwrap();
    let json_steps = plan["steps"].as_array().unwrap();
    assert_eq!(json_steps.len(), steps);
    // Every pose written is a 4 × 4 row-major matrix of finite numbers.
    for s in json_steps {
        let m = s["to"].as_array().unwrap();
        assert_eq!(m.len(), 16);
        assert!(m.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)));
    }
}

#[test]
fn demo_rejects_zero_trials_as_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_regrasp"))
        .args(["demo", "--trials", "0", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--trials 0"));
}
