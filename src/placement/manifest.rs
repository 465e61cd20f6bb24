//! The model folder and its `manifest.json`: where the placement networks are, which
//! architecture they are, and the sha256 every file must have before it is parsed.
//!
//! **Owns:** the folder precedence (argument, [`MODELS_ENV`], [`DEFAULT_MODEL_DIR`]), manifest
//! reading and validation, checked reads of model files. **Must not touch:** parsing or running
//! graphs (see [`super::engine`]).
//!
//! **Main types:** [`Manifest`], [`ManifestFile`].

use super::models::ModelError;
use super::preprocess::POINTS_PER_CLOUD;
use sha2::{Digest as _, Sha256};
use std::path::{Path, PathBuf};

/// The crate's shipped model folder (`<crate>/models`).
pub const DEFAULT_MODEL_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/models");

/// Environment variable that overrides [`DEFAULT_MODEL_DIR`] when no folder is given.
pub const MODELS_ENV: &str = "REGRASP_MODELS";

/// The manifest's `format` value.
pub const MANIFEST_FORMAT: &str = "regrasp-placement-models";

/// The manifest `version` this code reads.
pub const MANIFEST_VERSION: u64 = 1;

/// The manifest `architecture` this code runs: the classifier takes the kNN indices as inputs
/// (`docs/placement.md`, "Classifier v2").
pub const ARCHITECTURE: &str = "regrasp-small-v2";

/// One model file entry of the manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ManifestFile {
    /// File name relative to the manifest's folder.
    pub path: String,
    /// Lower-case hex sha256 of the file.
    pub sha256: String,
    /// File size, bytes.
    pub bytes: u64,
}

/// The two model files of the manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ManifestFiles {
    /// `placement-proposal.onnx`.
    pub proposal: ManifestFile,
    /// `placement-classifier.onnx`.
    pub classifier: ManifestFile,
}

/// `models/manifest.json` (written by `tools/train/export.py`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// Always [`MANIFEST_FORMAT`].
    pub format: String,
    /// Always [`MANIFEST_VERSION`].
    pub version: u64,
    /// Architecture tag; must be [`ARCHITECTURE`].
    pub architecture: String,
    /// Points per prepared cloud; must be [`POINTS_PER_CLOUD`].
    pub points_per_cloud: usize,
    /// The model files.
    pub files: ManifestFiles,
    /// How the models were trained (free-form, recorded only).
    #[serde(default)]
    pub training: serde_json::Value,
}

impl Manifest {
    /// Reads and validates `dir/manifest.json`.
    pub fn load(dir: &Path) -> Result<Manifest, ModelError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path).map_err(|source| ModelError::ManifestRead {
            path: path.clone(),
            source,
        })?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|source| ModelError::ManifestParse {
            path: path.clone(),
            source,
        })?;
        manifest.validate(&path)?;
        Ok(manifest)
    }

    fn validate(&self, path: &Path) -> Result<(), ModelError> {
        let bad = |field: &'static str, found: String, expected: &'static str| {
            Err(ModelError::BadManifest {
                path: path.to_path_buf(),
                field,
                found,
                expected,
            })
        };
        if self.format != MANIFEST_FORMAT {
            return bad("format", format!("{:?}", self.format), "\"regrasp-placement-models\"");
        }
        if self.version != MANIFEST_VERSION {
            return bad("version", self.version.to_string(), "1");
        }
        if self.architecture != ARCHITECTURE {
            return bad(
                "architecture",
                format!("{:?}", self.architecture),
                "\"regrasp-small-v2\" (a regrasp-small-v1 folder needs re-exporting with tools/train/export.py)",
            );
        }
        if self.points_per_cloud != POINTS_PER_CLOUD {
            return bad("points_per_cloud", self.points_per_cloud.to_string(), "1024");
        }
        let files = [
            ("files.proposal.path", "files.proposal.sha256", &self.files.proposal),
            (
                "files.classifier.path",
                "files.classifier.sha256",
                &self.files.classifier,
            ),
        ];
        for (path_field, sha_field, file) in files {
            let p = Path::new(&file.path);
            let plain = !file.path.is_empty() && p.components().all(|c| matches!(c, std::path::Component::Normal(_)));
            if !plain {
                return bad(
                    path_field,
                    format!("{:?}", file.path),
                    "a file name inside the model folder",
                );
            }
            let hex = file.sha256.len() == 64 && file.sha256.bytes().all(|b| b.is_ascii_hexdigit());
            if !hex {
                return bad(sha_field, format!("{:?}", file.sha256), "64 hexadecimal digits");
            }
        }
        Ok(())
    }
}

/// The model folder to use: `explicit` when given, else `$REGRASP_MODELS` when set and not
/// empty, else [`DEFAULT_MODEL_DIR`].
pub fn model_dir(explicit: Option<&Path>) -> PathBuf {
    if let Some(dir) = explicit {
        return dir.to_path_buf();
    }
    match std::env::var_os(MODELS_ENV) {
        Some(v) if !v.is_empty() => PathBuf::from(v),
        _ => PathBuf::from(DEFAULT_MODEL_DIR),
    }
}

/// Lower-case hex sha256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Reads a model file and checks it against its manifest entry (size, then sha256).
pub(super) fn read_checked(dir: &Path, entry: &ManifestFile) -> Result<(PathBuf, Vec<u8>), ModelError> {
    let path = dir.join(&entry.path);
    let expected = entry.sha256.to_ascii_lowercase();
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(ModelError::MissingFile {
                path,
                expected_sha256: expected,
            });
        }
        Err(source) => {
            return Err(ModelError::ReadFile {
                path,
                expected_sha256: expected,
                source,
            });
        }
    };
    let found = sha256_hex(&bytes);
    if found != expected {
        return Err(ModelError::Sha256Mismatch { path, found, expected });
    }
    Ok((path, bytes))
}
