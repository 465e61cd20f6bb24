//! Task files (`config/tasks/*.toml`): which object to regrasp, the grasp wanted, and how it
//! starts.
//!
//! **Owns:** the TOML form of a [`Task`] and its validation. **Must not touch:** scenes,
//! planning.
//!
//! ```toml
//! target = "spoon"                      # a scene object id
//! [target_grasp]                        # in the target's frame, m
//! p = [0.062, -0.007, 0.014]
//! q = [0.062, 0.007, 0.014]
//! approach = [0.0, 0.0, -1.0]           # unit, perpendicular to q - p
//! depth = 0.0075                        # optional, default 0
//! [start_grasp]                         # optional: the target starts in the hand with it
//! p = [-0.05, -0.018, 0.006]
//! q = [-0.05, 0.017, 0.006]
//! approach = [0.0, 0.0, -1.0]
//! ```

use super::problem::{Start, Task};
use crate::config_error::FieldError;
use crate::grasp::Grasp;
use nalgebra::{Point3, Vector3};
use std::path::{Path, PathBuf};

/// Why a task file was refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TaskFileError {
    /// The file cannot be read.
    #[error("{path}: cannot read the task file")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The file is not TOML of the task's form.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's message (line, column, the unknown or missing field).
        message: String,
    },
    /// Fields out of range; every bad field is listed.
    #[error("{path}: {}", fields.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Fields {
        /// The file.
        path: PathBuf,
        /// The bad fields.
        fields: Vec<FieldError>,
    },
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGrasp {
    p: [f64; 3],
    q: [f64; 3],
    approach: [f64; 3],
    #[serde(default)]
    depth: f64,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTask {
    target: String,
    target_grasp: RawGrasp,
    start_grasp: Option<RawGrasp>,
}

/// Reads and validates a task file.
pub fn load_task(path: &Path) -> Result<Task, TaskFileError> {
    let text = std::fs::read_to_string(path).map_err(|source| TaskFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_task(&text, path)
}

/// Parses a task file's text (`path` names it in errors).
pub fn parse_task(text: &str, path: &Path) -> Result<Task, TaskFileError> {
    let raw: RawTask = toml::from_str(text).map_err(|e| TaskFileError::Syntax {
        path: path.to_path_buf(),
        message: e.to_string().trim().replace('\n', " "),
    })?;
    let mut fields = Vec::new();
    if raw.target.trim().is_empty() {
        fields.push(FieldError::new("target", raw.target.clone(), "a scene object id"));
    }
    let target_grasp = grasp("target_grasp", &raw.target_grasp, &mut fields);
    let start_grasp = raw.start_grasp.as_ref().map(|g| grasp("start_grasp", g, &mut fields));
    if !fields.is_empty() {
        return Err(TaskFileError::Fields {
            path: path.to_path_buf(),
            fields,
        });
    }
    Ok(Task {
        target: raw.target,
        target_grasp,
        start: start_grasp.map_or(Start::Resting, |grasp| Start::InHand { grasp }),
    })
}

fn grasp(name: &str, raw: &RawGrasp, fields: &mut Vec<FieldError>) -> Grasp {
    let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
    for (field, v) in [("p", &raw.p), ("q", &raw.q), ("approach", &raw.approach)] {
        if !finite(v) {
            fields.push(FieldError::new(
                format!("{name}.{field}"),
                format!("{v:?}"),
                "3 finite numbers",
            ));
        }
    }
    let (p, q) = (Point3::from(raw.p), Point3::from(raw.q));
    let approach = Vector3::from(raw.approach);
    let width = (q - p).norm();
    if width < 1e-4 {
        fields.push(FieldError::new(
            format!("{name}.q"),
            format!("{:?}", raw.q),
            "a contact at least 0.1 mm from p",
        ));
    }
    let norm = approach.norm();
    if !(norm - 1.0).abs().lt(&1e-3) {
        fields.push(FieldError::new(
            format!("{name}.approach"),
            format!("{:?}", raw.approach),
            "a unit vector",
        ));
    } else if width >= 1e-4 && (approach.dot(&(q - p)) / width).abs() > 1e-3 {
        fields.push(FieldError::new(
            format!("{name}.approach"),
            format!("{:?}", raw.approach),
            "a direction perpendicular to q - p",
        ));
    }
    if !(raw.depth.is_finite() && (0.0..=0.1).contains(&raw.depth)) {
        fields.push(FieldError::new(
            format!("{name}.depth"),
            raw.depth,
            "0 <= value <= 0.1 m",
        ));
    }
    Grasp {
        p,
        q,
        approach,
        depth: raw.depth,
        quality: 1.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
target = "spoon"
[target_grasp]
p = [0.062, -0.007, 0.014]
q = [0.062, 0.007, 0.014]
approach = [0.0, 0.0, -1.0]
depth = 0.0075
[start_grasp]
p = [-0.05, -0.018, 0.006]
q = [-0.05, 0.017, 0.006]
approach = [0.0, 0.0, -1.0]
"#;

    #[test]
    fn a_task_file_reads_into_a_task() {
        let task = parse_task(GOOD, Path::new("t.toml")).unwrap();
        assert_eq!(task.target, "spoon");
        assert!((task.target_grasp.depth - 0.0075).abs() < 1e-12);
        assert!(matches!(task.start, Start::InHand { grasp } if grasp.depth == 0.0));
        let resting = GOOD.split("[start_grasp]").next().unwrap();
        assert_eq!(parse_task(resting, Path::new("t.toml")).unwrap().start, Start::Resting);
    }

    #[test]
    fn bad_task_files_name_the_file_and_field() {
        let unknown = GOOD.replace("depth = 0.0075", "depht = 0.0075");
        let e = parse_task(&unknown, Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.starts_with("t.toml:") && e.contains("depht"), "{e}");
        let slanted = GOOD.replace(
            "approach = [0.0, 0.0, -1.0]\ndepth",
            "approach = [0.0, 0.6, -0.8]\ndepth",
        );
        let e = parse_task(&slanted, Path::new("t.toml")).unwrap_err().to_string();
        assert!(
            e.contains("target_grasp.approach") && e.contains("perpendicular"),
            "{e}"
        );
        let deep = GOOD.replace("depth = 0.0075", "depth = -1.0");
        let e = parse_task(&deep, Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.contains("target_grasp.depth") && e.contains("-1"), "{e}");
        let missing = GOOD.replace("target = \"spoon\"", "");
        let e = parse_task(&missing, Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.contains("target"), "{e}");
    }
}
