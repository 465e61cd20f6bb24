//! `regrasp eval plan` end to end on a one-problem suite: the problem's scene and task are
//! written where `regrasp plan` can replay them, both searches run and are verified, and the
//! report carries the headline figures. Bad arguments exit with code 2.

use std::process::Command;

fn regrasp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
        .args(args)
        .output()
        .expect("the binary runs")
}

#[test]
fn a_one_problem_suite_is_planned_verified_reported_and_replayable() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("suite.md");
    let report_arg = report.to_string_lossy().to_string();
    let run = regrasp(&[
        "eval",
        "plan",
        "--problems",
        "1",
        "--split",
        "train",
        "--trials",
        "1",
        "--out",
        &report_arg,
    ]);
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stdout}\n{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("suite.json")).unwrap()).unwrap();
    let rate = json["verified_success_rate"].as_f64().expect("a headline rate");
    assert!((0.0..=1.0).contains(&rate));
    // Planning again after a failed run can only add successes.
    let closed_loop = json["closed_loop_success_rate"].as_f64().expect("a closed-loop rate");
    assert!((rate..=1.0).contains(&closed_loop), "{closed_loop} against {rate}");
    assert!(json["median_planning_s"].as_f64().is_some_and(|s| s > 0.0));
    let searches = json["searches"].as_array().unwrap();
    assert_eq!(searches.len(), 2, "best-first and dfs side by side");
    assert_eq!(searches[0]["search"], "best-first");
    // Problem 0 is the first category's (the spoon's) in-hand problem: a start grasp is given.
    let problems = json["problems"].as_array().unwrap();
    assert_eq!(problems.len(), 1);
    assert_eq!(problems[0]["problem"]["kind"], "in-hand");
    let md = std::fs::read_to_string(&report).unwrap();
    assert!(md.contains("| best-first |") && md.contains("| depth-first |"), "{md}");
    // The problem replays through `regrasp plan` from the files the suite wrote.
    let problem_dir = dir.path().join("suite-problems").join("00-spoon-in-hand");
    let task = std::fs::read_to_string(problem_dir.join("task.toml")).unwrap();
    assert!(task.contains("[start_grasp]"), "{task}");
    let out = problem_dir.join("replay.json");
    let replay = regrasp(&[
        "plan",
        "--scene",
        &problem_dir.join("scene.toml").to_string_lossy(),
        "--task",
        &problem_dir.join("task.toml").to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
    ]);
    // A plan (exit 0) or a reasoned "no plan" (exit 1), never bad input.
    assert!(
        matches!(replay.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    assert!(out.exists());
}

#[test]
fn unknown_searches_and_empty_suites_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.md").to_string_lossy().to_string();
    let run = regrasp(&["eval", "plan", "--searches", "best-first,astar", "--out", &out]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("astar"));
    let run = regrasp(&["eval", "plan", "--problems", "0", "--out", &out]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--problems 0"));
}
