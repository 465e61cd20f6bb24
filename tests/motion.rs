//! `regrasp motion` end to end: a timed joint trajectory to a TCP pose in a scene whose objects
//! the planner sees only as rendered partial clouds, and its bad-input errors.

use std::process::Command;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenes/spoon-in-mug.toml");

fn motion(from: &str, to: &str, out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
        .args(["motion", "--from", from, "--to", to, "--scene", SCENE, "--out"])
        .arg(out)
        .output()
        .expect("the binary runs")
}

#[test]
fn a_motion_above_the_mug_is_written_sampled_and_within_limits() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("traj.json");
    // 15 cm above the mug rim, gripper pointing down.
    let run = motion("2.9,-1.6,1.6,-1.6,-1.57,0", "0.0,0.0,0.25,3.14159,0,0", &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(t["period_s"], 0.002);
    let positions = t["positions"].as_array().unwrap();
    assert!(positions.len() > 100);
    let q = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    assert_eq!(q(&positions[0]), vec![2.9, -1.6, 1.6, -1.6, -1.57, 0.0]);
    // Finite-difference speeds stay under the default 1.05 rad/s.
    for pair in positions.windows(2) {
        let (a, b) = (q(&pair[0]), q(&pair[1]));
        for j in 0..6 {
            assert!((b[j] - a[j]).abs() / 0.002 <= 1.05 + 1e-9);
        }
    }
}

#[test]
fn bad_vectors_and_unreachable_goals_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("traj.json");
    let run = motion("2.9,-1.6,1.6", "0,0,0.25,3.14,0,0", &out);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("3 numbers, expected 6"));
    let run = motion("2.9,-1.6,1.6,-1.6,-1.57,NaN", "0,0,0.25,3.14,0,0", &out);
    assert_eq!(run.status.code(), Some(2));
    // 3 m away: no inverse kinematics solution.
    let run = motion("2.9,-1.6,1.6,-1.6,-1.57,0", "3.0,0,0.25,3.14,0,0", &out);
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("no inverse kinematics solution"), "{stderr}");
    assert!(!out.exists(), "nothing is written on failure");
}
