//! Reading a placement dataset written by `regrasp dataset generate` (`docs/dataset.md`): the
//! manifest's item list, an item's clouds and its labelled candidates.
//!
//! **Owns:** the checks of what the evaluation and the Jiang et al. training read (array names,
//! dtypes, shapes, pose validity). **Must not touch:** the byte format (it calls
//! [`crate::dataset::npz::parse_npz`]) and the file and array names' definitions (it imports
//! them from [`crate::dataset::format`]).
//! **Main types:** [`Dataset`], [`DatasetEntry`], [`ItemClouds`], [`ItemCandidates`].

use super::EvalError;
use crate::dataset::format::{FORMAT_NAME, FORMAT_VERSION, MANIFEST_FILE, META_FILE, item_dir};
use crate::dataset::npz::{Array, Element, parse_npz};
use crate::geometry::{Frame, PointCloud, Pose, pose_from_row_major};
use crate::placement::PlacementQuery;
use nalgebra::Point3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The clouds file of an item.
pub const CLOUDS_FILE: &str = "clouds.npz";
/// The candidates file of an item.
pub const CANDIDATES_FILE: &str = "candidates.npz";

/// One entry of a manifest's item list.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct DatasetEntry {
    /// Position in the split's item list.
    pub index: usize,
    /// Folder name under `items/`.
    pub name: String,
    /// `pair`, `object_on_table` or `support_on_table`.
    pub kind: String,
    /// `<support category>-<object category>`, e.g. `mug-fork`, `table-spoon`.
    pub group: String,
    /// The support's instance name (`table` for the bare table).
    pub support: String,
    /// The object's instance name.
    pub object: String,
}

impl DatasetEntry {
    /// Whether the item is one of the paper's support–object pairs (not a table item).
    pub fn is_pair(&self) -> bool {
        self.kind == "pair"
    }
}

#[derive(serde::Deserialize)]
struct RawManifest {
    format: String,
    format_version: u32,
    seed: u64,
    split: String,
    items: Vec<DatasetEntry>,
}

/// An opened dataset folder: its manifest's split, seed and items.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The folder.
    pub root: PathBuf,
    /// `train` or `test`.
    pub split: String,
    /// The base seed it was generated with.
    pub seed: u64,
    /// The items of the manifest, in order.
    pub items: Vec<DatasetEntry>,
}

impl Dataset {
    /// Opens `root`, reading and checking `manifest.json` (format name and version).
    pub fn open(root: &Path) -> Result<Dataset, EvalError> {
        let path = root.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|source| EvalError::Io {
            action: "read",
            path: path.clone(),
            source,
        })?;
        let raw: RawManifest = serde_json::from_str(&text).map_err(|source| EvalError::Json {
            path: path.clone(),
            source,
        })?;
        if raw.format != FORMAT_NAME {
            return Err(EvalError::Format {
                path,
                field: "format".into(),
                found: raw.format,
                expected: FORMAT_NAME.into(),
            });
        }
        if raw.format_version != FORMAT_VERSION {
            return Err(EvalError::Format {
                path,
                field: "format_version".into(),
                found: raw.format_version.to_string(),
                expected: FORMAT_VERSION.to_string(),
            });
        }
        Ok(Dataset {
            root: root.to_path_buf(),
            split: raw.split,
            seed: raw.seed,
            items: raw.items,
        })
    }

    /// The folder of an item.
    pub fn item_dir(&self, entry: &DatasetEntry) -> PathBuf {
        item_dir(&self.root, &entry.name)
    }

    /// Whether an item is complete on disk (its `meta.json`, written last, exists).
    pub fn is_complete(&self, entry: &DatasetEntry) -> bool {
        self.item_dir(entry).join(META_FILE).is_file()
    }

    /// Reads an item's `clouds.npz`.
    pub fn clouds(&self, entry: &DatasetEntry) -> Result<ItemClouds, EvalError> {
        ItemClouds::read(&self.item_dir(entry).join(CLOUDS_FILE))
    }

    /// Reads an item's `candidates.npz`.
    pub fn candidates(&self, entry: &DatasetEntry) -> Result<ItemCandidates, EvalError> {
        ItemCandidates::read(&self.item_dir(entry).join(CANDIDATES_FILE))
    }
}

/// An item's observed clouds (world frame) and the poses the shapes were rendered in.
#[derive(Clone, Debug)]
pub struct ItemClouds {
    /// Object points per view, world frame, m.
    pub object_views: Vec<Vec<Point3<f32>>>,
    /// Support points per view, world frame, m.
    pub support_views: Vec<Vec<Point3<f32>>>,
    /// The pose the object was rendered in (identity in generated data).
    pub object_in_world: Pose,
    /// The pose the support was rendered in (identity in generated data).
    pub support_in_world: Pose,
}

impl ItemClouds {
    /// Reads and checks `clouds.npz` at `path`.
    pub fn read(path: &Path) -> Result<ItemClouds, EvalError> {
        let arrays = read_npz(path)?;
        let object_views = views(path, &arrays, "object_views")?;
        let support_views = views(path, &arrays, "support_views")?;
        let object_in_world = single_pose(path, &arrays, "object_in_world")?;
        let support_in_world = single_pose(path, &arrays, "support_in_world")?;
        Ok(ItemClouds {
            object_views,
            support_views,
            object_in_world,
            support_in_world,
        })
    }

    /// The query of the evaluation protocol: the object's and the support's `views` concatenated
    /// (world frame). Fails when a view index is out of range.
    pub fn query(&self, views: &[usize]) -> Result<PlacementQuery, EvalError> {
        let take = |all: &Vec<Vec<Point3<f32>>>, which: &'static str| -> Result<PointCloud, EvalError> {
            let mut points = Vec::new();
            for &v in views {
                let view = all.get(v).ok_or(EvalError::MissingView {
                    which,
                    view: v,
                    views: all.len(),
                })?;
                points.extend_from_slice(view);
            }
            Ok(PointCloud::new(Frame::world(), points))
        };
        Ok(PlacementQuery {
            object: take(&self.object_views, "object")?,
            support: take(&self.support_views, "support")?,
        })
    }

    /// The dataset's placement `object_in_support` as the world-frame motion `T` of the observed
    /// object: `T = support_in_world · P · object_in_world⁻¹`.
    pub fn world_transform(&self, object_in_support: &Pose) -> Pose {
        self.support_in_world * object_in_support * self.object_in_world.inverse()
    }

    /// The inverse of [`ItemClouds::world_transform`]: `P = support_in_world⁻¹ · T · object_in_world`.
    pub fn object_in_support(&self, placement: &Pose) -> Pose {
        self.support_in_world.inverse() * placement * self.object_in_world
    }
}

/// An item's candidate poses and their robust labels.
#[derive(Clone, Debug)]
pub struct ItemCandidates {
    /// Candidate poses, object in support frame.
    pub poses: Vec<Pose>,
    /// Robust stability label of each.
    pub stable: Vec<bool>,
    /// `contact` code: 1 stable and touching, 0 stable and not touching, 255 unknown.
    pub contact: Vec<u8>,
    /// `source` code: 0 drop, 1 random, 2 perturbation.
    pub source: Vec<u8>,
}

impl ItemCandidates {
    /// Reads and checks `candidates.npz` at `path`.
    pub fn read(path: &Path) -> Result<ItemCandidates, EvalError> {
        let arrays = read_npz(path)?;
        let poses = poses(path, &arrays, "poses")?;
        let n = poses.len();
        let stable: Vec<u8> = vector(path, &arrays, "stable", n)?;
        let contact = vector(path, &arrays, "contact", n)?;
        let source = vector(path, &arrays, "source", n)?;
        Ok(ItemCandidates {
            poses,
            stable: stable.into_iter().map(|s| s == 1).collect(),
            contact,
            source,
        })
    }
}

fn read_npz(path: &Path) -> Result<BTreeMap<String, Array>, EvalError> {
    let bytes = std::fs::read(path).map_err(|source| EvalError::Io {
        action: "read",
        path: path.to_path_buf(),
        source,
    })?;
    parse_npz(&bytes).map_err(|source| EvalError::Archive {
        path: path.to_path_buf(),
        source: Box::new(source),
    })
}

fn array<'a, T: Element>(
    path: &Path,
    arrays: &'a BTreeMap<String, Array>,
    name: &str,
) -> Result<(&'a Array, Vec<T>), EvalError> {
    let a = arrays.get(name).ok_or_else(|| EvalError::MissingArray {
        path: path.to_path_buf(),
        name: name.into(),
    })?;
    let values = a.values::<T>().ok_or_else(|| EvalError::ArrayType {
        path: path.to_path_buf(),
        name: name.into(),
        found: a.dtype.descr(),
        expected: T::DTYPE.descr(),
    })?;
    Ok((a, values))
}

fn bad_shape(path: &Path, name: &str, found: &[usize], expected: &str) -> EvalError {
    EvalError::ArrayShape {
        path: path.to_path_buf(),
        name: name.into(),
        found: found.to_vec(),
        expected: expected.into(),
    }
}

fn views(path: &Path, arrays: &BTreeMap<String, Array>, name: &str) -> Result<Vec<Vec<Point3<f32>>>, EvalError> {
    let (a, values) = array::<f32>(path, arrays, name)?;
    let [v, p, 3] = a.shape[..] else {
        return Err(bad_shape(path, name, &a.shape, "[V, P, 3]"));
    };
    if v == 0 || p == 0 {
        return Err(bad_shape(path, name, &a.shape, "[V ≥ 1, P ≥ 1, 3]"));
    }
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        return Err(EvalError::NonFinite {
            path: path.to_path_buf(),
            name: name.into(),
            index: i,
        });
    }
    Ok(values
        .chunks_exact(p * 3)
        .map(|view| view.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect())
        .collect())
}

fn pose_list(path: &Path, name: &str, values: &[f64]) -> Result<Vec<Pose>, EvalError> {
    values
        .chunks_exact(16)
        .enumerate()
        .map(|(i, m)| {
            let mut row = [0.0; 16];
            row.copy_from_slice(m);
            pose_from_row_major(&row).map_err(|source| EvalError::BadPose {
                path: path.to_path_buf(),
                name: name.into(),
                index: i,
                source: Box::new(source),
            })
        })
        .collect()
}

fn single_pose(path: &Path, arrays: &BTreeMap<String, Array>, name: &str) -> Result<Pose, EvalError> {
    let (a, values) = array::<f64>(path, arrays, name)?;
    if a.shape != [4, 4] {
        return Err(bad_shape(path, name, &a.shape, "[4, 4]"));
    }
    let mut poses = pose_list(path, name, &values)?;
    poses.pop().ok_or_else(|| bad_shape(path, name, &a.shape, "[4, 4]"))
}

fn poses(path: &Path, arrays: &BTreeMap<String, Array>, name: &str) -> Result<Vec<Pose>, EvalError> {
    let (a, values) = array::<f64>(path, arrays, name)?;
    if !matches!(a.shape[..], [_, 4, 4]) {
        return Err(bad_shape(path, name, &a.shape, "[N, 4, 4]"));
    }
    pose_list(path, name, &values)
}

fn vector<T: Element>(
    path: &Path,
    arrays: &BTreeMap<String, Array>,
    name: &str,
    n: usize,
) -> Result<Vec<T>, EvalError> {
    let (a, values) = array::<T>(path, arrays, name)?;
    if a.shape != [n] {
        return Err(bad_shape(path, name, &a.shape, &format!("[{n}] (one per pose)")));
    }
    Ok(values)
}
