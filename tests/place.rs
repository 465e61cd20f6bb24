//! `regrasp place` end to end on clouds rendered by `regrasp render` from the shipped scenes: the
//! output is a list of rigid 4×4 matrices with their scores beside, reproducible from the seed;
//! bad input (unreadable or empty PLY, unknown method, missing, corrupt or regrasp-small-v1 models)
//! exits with 2 and names the file or value.
//!
//! **Owns:** these command-level checks. **Must not touch:** files outside temp dirs and
//! `CARGO_TARGET_TMPDIR` (it only reads the shipped scenes and models).
//!
//! **Main types:** none; helpers `rendered`, `place`.

use regrasp::geometry::pose_from_row_major;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn regrasp_bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_regrasp"))
}

/// The `top` camera's object and support clouds of `hammer-on-box.toml` (rendered once, without
/// noise): (hammer.ply, box.ply).
fn rendered() -> &'static (PathBuf, PathBuf) {
    static CLOUDS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    CLOUDS.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("place-render");
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/scenes/hammer-on-box.toml");
        let run = regrasp_bin()
            .args(["render", "--scene"])
            .arg(&scene)
            .arg("--out")
            .arg(&out)
            .arg("--no-noise")
            .output()
            .unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let objects = out.join("top").join("objects");
        (objects.join("hammer.ply"), objects.join("box.ply"))
    })
}

/// Runs `regrasp place` on the rendered clouds with `args`, writing into `dir`; returns the exit
/// code, stderr, and (on success) the poses and the scores object.
fn place(dir: &Path, args: &[&str]) -> (Option<i32>, String, Vec<Vec<f64>>, serde_json::Value) {
    let (object, support) = rendered();
    let out = dir.join("poses.json");
    let run = regrasp_bin()
        .arg("place")
        .arg("--object")
        .arg(object)
        .arg("--support")
        .arg(support)
        .arg("--out")
        .arg(&out)
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    if !run.status.success() {
        return (run.status.code(), stderr, Vec::new(), serde_json::Value::Null);
    }
    let poses: Vec<Vec<f64>> = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let scores = serde_json::from_str(&std::fs::read_to_string(dir.join("poses.scores.json")).unwrap()).unwrap();
    (run.status.code(), stderr, poses, scores)
}

/// Every pose is a rigid 16-number matrix; the scores match the poses, best first, above the
/// threshold.
fn check_output(poses: &[Vec<f64>], scores: &serde_json::Value, threshold: f64) -> Vec<f64> {
    let s: Vec<f64> = scores["scores"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(s.len(), poses.len());
    assert_eq!(scores["accepted"].as_u64(), Some(poses.len() as u64));
    for (i, p) in poses.iter().enumerate() {
        let m: [f64; 16] = p.clone().try_into().unwrap();
        pose_from_row_major(&m).unwrap_or_else(|e| panic!("pose {i}: {e}"));
    }
    assert!(s.iter().all(|&v| v > threshold && v <= 1.0), "{s:?}");
    assert!(s.windows(2).all(|w| w[0] >= w[1]), "not best first: {s:?}");
    s
}

#[test]
fn random_placements_of_rendered_clouds_are_rigid_and_above_the_box() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err, poses, scores) = place(dir.path(), &["--method", "random", "--n", "16", "--seed", "3"]);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(poses.len(), 16);
    assert_eq!(check_output(&poses, &scores, 0.8), vec![1.0; 16]);
    assert_eq!(scores["method"], "random");
    // Every placed reference point is between the support cloud's top and 2 cm above it.
    let (_, support) = rendered();
    let top = regrasp::geometry::ply::read_ply(support)
        .unwrap()
        .vertices
        .iter()
        .map(|p| p.z)
        .fold(f64::NEG_INFINITY, f64::max);
    let (object, _) = rendered();
    let obj: Vec<nalgebra::Point3<f32>> = regrasp::geometry::ply::read_ply(object)
        .unwrap()
        .vertices
        .iter()
        .map(|p| p.cast::<f32>())
        .collect();
    // The object's reference point: its prepared cloud's centring offset (bottom centre).
    let offset = regrasp::placement::preprocess::PreparedCloud::new(&obj).unwrap().offset;
    for p in &poses {
        let m: [f64; 16] = p.clone().try_into().unwrap();
        let pose = pose_from_row_major(&m).unwrap();
        let reference = pose * nalgebra::Point3::from(offset);
        assert!(
            reference.z >= top - 1e-3 && reference.z <= top + 0.02 + 1e-3,
            "{reference:?}, top {top}"
        );
    }
}

#[test]
fn learned_placements_are_rigid_scored_and_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["--method", "learned", "--n", "16", "--seed", "5", "--threshold", "0"];
    let (code, err, poses, scores) = place(dir.path(), &args);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(scores["proposed"], 16);
    let s = check_output(&poses, &scores, 0.0);
    assert_eq!(s.len() + scores["rejected_scores"].as_array().unwrap().len(), 16);
    let (_, _, again, _) = place(dir.path(), &args);
    assert_eq!(poses, again, "same seed, different poses");
    let (_, _, other, _) = place(
        dir.path(),
        &["--method", "learned", "--n", "16", "--seed", "6", "--threshold", "0"],
    );
    assert_ne!(poses, other, "the seed is ignored");
}

#[test]
fn bad_input_exits_with_2_and_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let (object, support) = rendered();
    let run = |args: &[&std::ffi::OsStr]| {
        let out = regrasp_bin()
            .arg("place")
            .args(args)
            .arg("--out")
            .arg(dir.path().join("p.json"))
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let os = |s: &'static str| std::ffi::OsStr::new(s);
    // An unreadable PLY.
    let missing = dir.path().join("nowhere.ply");
    let (code, err) = run(&[
        os("--object"),
        missing.as_os_str(),
        os("--support"),
        support.as_os_str(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("nowhere.ply") && err.contains("object"), "{err}");
    // A PLY without points.
    let empty = dir.path().join("empty.ply");
    regrasp::geometry::ply::write_cloud_ply(&empty, &[], Default::default()).unwrap();
    let (code, err) = run(&[os("--object"), object.as_os_str(), os("--support"), empty.as_os_str()]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("empty.ply") && err.contains("support"), "{err}");
    // An unknown method and a threshold out of range.
    let base = [os("--object"), object.as_os_str(), os("--support"), support.as_os_str()];
    let (code, err) = run(&[&base[..], &[os("--method"), os("teleport")]].concat());
    assert_eq!(code, Some(2));
    assert!(err.contains("teleport"), "{err}");
    let (code, err) = run(&[&base[..], &[os("--threshold"), os("1.5")]].concat());
    assert_eq!(code, Some(2));
    assert!(err.contains("--threshold 1.5"), "{err}");
    // A model folder without a manifest.
    let (code, err) = run(&[&base[..], &[os("--models"), dir.path().as_os_str()]].concat());
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("manifest.json"), "{err}");
}

#[test]
fn a_corrupt_model_file_is_named_with_its_expected_sha256() {
    let models = regrasp::placement::models::model_dir(None);
    let manifest = regrasp::placement::models::Manifest::load(&models).unwrap_or_else(|e| panic!("{e}"));
    let dir = tempfile::tempdir().unwrap();
    for name in [
        "manifest.json",
        &manifest.files.proposal.path,
        &manifest.files.classifier.path,
    ] {
        std::fs::copy(models.join(name), dir.path().join(name)).unwrap();
    }
    let file = dir.path().join(&manifest.files.classifier.path);
    let mut bytes = std::fs::read(&file).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&file, bytes).unwrap();
    let (code, err, _, _) = place(
        dir.path(),
        &["--method", "learned", "--models", dir.path().to_str().unwrap()],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains(&manifest.files.classifier.path) && err.contains(&manifest.files.classifier.sha256),
        "{err}"
    );
}

#[test]
fn a_regrasp_small_v1_model_folder_is_refused_by_name() {
    let models = regrasp::placement::models::model_dir(None);
    let text = std::fs::read_to_string(models.join("manifest.json")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let v1 = text.replace("\"regrasp-small-v2\"", "\"regrasp-small-v1\"");
    assert_ne!(v1, text, "the shipped manifest is not regrasp-small-v2");
    std::fs::write(dir.path().join("manifest.json"), v1).unwrap();
    let (code, err, _, _) = place(
        dir.path(),
        &["--method", "learned", "--models", dir.path().to_str().unwrap()],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("manifest.json") && err.contains("architecture") && err.contains("regrasp-small-v2"),
        "{err}"
    );
}
