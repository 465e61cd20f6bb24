//! `regrasp eval placement` and `regrasp train jiang` end to end on tiny generated datasets: the
//! report files' structure, numbers in range, results independent of `--jobs`, a trained Jiang
//! model that loads and evaluates, and bad input exiting with code 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
}

fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Generates a dataset once per test binary (kept in a temp dir for the process's life).
fn dataset(split: &str, pairs: &str, candidates: &str) -> PathBuf {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let root = DIR.get_or_init(|| tempfile::tempdir().unwrap()).path();
    let out = root.join(format!("{split}-{pairs}-{candidates}"));
    if !out.join("manifest.json").exists() {
        ok(bin()
            .args([
                "dataset",
                "generate",
                "--split",
                split,
                "--pairs",
                pairs,
                "--candidates",
                candidates,
            ])
            .args(["--trials", "1", "--jobs", "2", "--out"])
            .arg(&out)
            .output()
            .unwrap());
    }
    out
}

fn test_set() -> &'static PathBuf {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| dataset("test", "8", "4"))
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn eval(data: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["eval", "placement", "--data"])
        .arg(data)
        .args(["--rounds", "1", "--n", "8", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn in_unit(v: &serde_json::Value) -> bool {
    v.as_f64().is_some_and(|x| (0.0..=1.0).contains(&x))
}

#[test]
fn random_on_a_tiny_test_set_writes_both_reports_with_numbers_in_range() {
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("sub/report.md");
    ok(eval(test_set(), &md, &["--methods", "random", "--jobs", "1"]));
    let text = std::fs::read_to_string(&md).unwrap();
    assert!(text.contains("| random |") && text.contains("bowl-fork"), "{text}");
    let r = read_json(&md.with_extension("json"));
    assert_eq!(r["format"], "regrasp-placement-eval");
    assert_eq!(r["split"], "test");
    assert!(r["command"].as_str().unwrap().contains("eval placement"));
    assert_eq!(r["round_seeds"].as_array().unwrap().len(), 1);
    assert_eq!(r["judge"]["drop_height"].as_f64(), Some(0.01));
    let m = &r["methods"]["random"];
    // Random accepts everything: coverage 1, accuracy defined, diversity at most n.
    assert_eq!(m["coverage"].as_f64(), Some(1.0));
    assert!(in_unit(&m["mean_accuracy"]), "{m}");
    let div = m["mean_diversity"].as_f64().unwrap();
    assert!((0.0..=8.0).contains(&div));
    assert!(m["mean_diversity_settled"].as_f64().unwrap() <= 8.0);
    assert_eq!(m["categories"].as_object().unwrap().len(), 8, "the 8 paper categories");
    for (name, c) in m["categories"].as_object().unwrap() {
        assert!(!name.starts_with("table"), "{name}");
        assert_eq!(c["entries"], 1);
        assert!(in_unit(&c["accuracy"]));
    }
    assert_eq!(m["per_round"].as_array().unwrap().len(), 1);
    let entries = r["entries"].as_array().unwrap();
    assert_eq!(entries.len(), 8);
    for e in entries {
        assert_eq!((e["proposed"].as_u64(), e["accepted"].as_u64()), (Some(8), Some(8)));
        assert!(e["stable"].as_u64().unwrap() <= 8);
        assert!(e["diversity"].as_u64() <= e["stable"].as_u64());
    }
    // The same run with more workers gives the same numbers.
    let md2 = dir.path().join("jobs2.md");
    ok(eval(test_set(), &md2, &["--methods", "random", "--jobs", "3"]));
    let r2 = read_json(&md2.with_extension("json"));
    assert_eq!(r["entries"], r2["entries"]);
    assert_eq!(r["methods"], r2["methods"]);
}

#[test]
fn jiang_trains_on_a_tiny_train_set_and_evaluates() {
    let train = dataset("train", "17", "8");
    let models = tempfile::tempdir().unwrap();
    let model = models.path().join("jiang-svm.json");
    let out = ok(bin()
        .args(["train", "jiang", "--data"])
        .arg(&train)
        .args(["--max-samples", "60", "--calibration-samples", "40", "--out"])
        .arg(&model)
        .output()
        .unwrap());
    assert!(String::from_utf8_lossy(&out.stdout).contains("validation"));
    let m = read_json(&model);
    assert_eq!(m["format"], "regrasp-jiang-svm");
    assert_eq!(
        m["feature_names"].as_array().unwrap().len(),
        m["mean"].as_array().unwrap().len()
    );
    assert!(m["training"]["validation_items"].as_u64().unwrap() >= 1);
    assert!(in_unit(&m["training"]["validation"]["accuracy_decision"]));
    let report = models.path().join("report.md");
    ok(eval(
        test_set(),
        &report,
        &[
            "--methods",
            "jiang,jiang+heuristic",
            "--pairs",
            "2",
            "--models",
            models.path().to_str().unwrap(),
        ],
    ));
    let r = read_json(&report.with_extension("json"));
    for method in ["jiang", "heuristic"] {
        let m = &r["methods"][method];
        assert!(in_unit(&m["coverage"]), "{method}: {m}");
        assert!(m["mean_accuracy"].is_null() || in_unit(&m["mean_accuracy"]));
        assert_eq!(m["entries"], 2);
    }
}

fn exit_code(out: &Output) -> Option<i32> {
    out.status.code()
}

#[test]
fn bad_input_exits_with_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let md = dir.path().join("r.md");
    let missing = dir.path().join("no-such-dataset");
    let out = eval(&missing, &md, &["--methods", "random"]);
    assert_eq!(exit_code(&out), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such-dataset"));
    let out = eval(test_set(), &md, &["--methods", "random,teleport"]);
    assert_eq!(exit_code(&out), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("teleport"));
    let out = eval(test_set(), &md, &["--methods", "random", "--pairs", "0"]);
    assert_eq!(exit_code(&out), Some(2));
    // A missing Jiang model is bad input too, naming the file.
    let out = eval(
        test_set(),
        &md,
        &["--methods", "jiang", "--models", dir.path().to_str().unwrap()],
    );
    assert_eq!(exit_code(&out), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("jiang-svm.json"));
    // Training refuses a missing folder and the test split.
    let out = bin().args(["train", "jiang", "--data"]).arg(&missing).output().unwrap();
    assert_eq!(exit_code(&out), Some(2));
    let out = bin()
        .args(["train", "jiang", "--data"])
        .arg(test_set())
        .arg("--out")
        .arg(dir.path().join("m.json"))
        .output()
        .unwrap();
    assert_eq!(exit_code(&out), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("split"));
    assert!(!md.exists());
}
