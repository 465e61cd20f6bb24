//! `regrasp plan` end to end on the paper's Figure 1 scene: the spoon held by its bowl is put
//! down once (a place with the start grasp) so that it can be taken by the handle; the learned
//! placement and the robot checks run on the rendered clouds only, and `--verify` executes the
//! plan in physics on the true meshes and reports its verdict. Bad tasks exit with code 2.

use std::path::Path;
use std::process::Command;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenes/spoon-in-hand.toml");
const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/config/tasks/spoon-by-handle.toml");

fn plan(task: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
        .args(["plan", "--scene", SCENE, "--task"])
        .arg(task)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("the binary runs")
}

#[test]
fn the_spoon_held_by_its_bowl_is_put_down_and_taken_by_the_handle() {
    let dir = std::env::temp_dir().join(format!("regrasp-plan-{}", std::process::id()));
    let out = dir.join("plan.json");
    let run = plan(
        Path::new(TASK),
        &out,
        &["--target-only", "--max-steps", "2", "--verify"],
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    // A plan is found; whether it works in physics is the verification's verdict (exit 0 or 1,
    // measured over many problems by `regrasp eval plan`), never bad input.
    assert!(matches!(run.status.code(), Some(0 | 1)), "{stdout}\n{stderr}");
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let steps = json["steps"].as_array().expect("a plan");
    assert!(!steps.is_empty() && steps.len() <= 2, "{json:#}");
    // The first step places the spoon from the hand: no pick, the start grasp.
    assert!(steps[0]["pick_joints"].is_null());
    assert_eq!(steps[0]["object"], "spoon");
    assert_eq!(steps[0]["place_joints"].as_array().map(Vec::len), Some(6));
    assert_eq!(json["final_joints"].as_array().map(Vec::len), Some(6));
    // The placement rests low on the table (the spoon lies flat, a few millimetres off).
    let to = steps[0]["to"].as_array().unwrap();
    assert!(to[11].as_f64().unwrap().abs() < 0.03, "{to:?}");
    assert!(stdout.contains("pick-and-place steps"), "{stdout}");
    // Executed in physics on the true meshes: the verdict is written, and the exit code is 0
    // exactly when it is a success: the last run (the plan as found, or a plan made again
    // after it failed) ended with the target grasp held.
    let verification: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("verify.json")).unwrap()).unwrap();
    let success = verification["success"].as_bool().expect("a verdict");
    assert_eq!(run.status.success(), success, "{verification:#}");
    let runs = verification["runs"].as_array().expect("the runs");
    assert!((1..=3).contains(&runs.len()), "at most 2 re-plans: {verification:#}");
    let last = runs.last().unwrap();
    assert_eq!(
        success,
        last["first_failure"].is_null() && last["success"] == true,
        "{verification:#}"
    );
    // Every run before the last failed (planning again follows a failure only).
    assert!(
        runs[..runs.len() - 1].iter().all(|r| r["success"] == false),
        "{verification:#}"
    );
    assert!(
        runs[0]["steps"][0]["settle_offset_m"]
            .as_f64()
            .is_some_and(f64::is_finite)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_tasks_exit_with_code_2_and_say_why() {
    let dir = std::env::temp_dir().join(format!("regrasp-plan-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let task = dir.join("task.toml");
    let good = std::fs::read_to_string(TASK).unwrap();
    std::fs::write(&task, good.replace("target = \"spoon\"", "target = \"teapot\"")).unwrap();
    let run = plan(&task, &dir.join("plan.json"), &[]);
    assert_eq!(run.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("`teapot`") && stderr.contains("spoon, mug"), "{stderr}");
    // The first `depth` is the target grasp's.
    std::fs::write(&task, good.replacen("depth = 0.0152", "depth = 0.5", 1)).unwrap();
    let run = plan(&task, &dir.join("plan.json"), &[]);
    assert_eq!(run.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("task.toml") && stderr.contains("target_grasp.depth"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
