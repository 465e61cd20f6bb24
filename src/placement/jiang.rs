//! The Jiang et al. baseline (ICRA 2012, "Learning to place new objects"), from clouds only:
//! hand-crafted geometric features of a (placement, object cloud, support cloud) triple scored by
//! a Gaussian-kernel SVM with a Platt-scaled probability, over random or heuristic candidates.
//!
//! **Owns:** the feature definitions ([`FEATURE_NAMES`]), the SVM model file
//! (`models/jiang-svm.json`, [`JiangModel`]) and its training ([`train`]), and [`JiangPlacer`].
//! **Must not touch:** meshes or physics (only the query's clouds are used), the dataset files
//! (training takes in-memory samples), the candidate samplers (they are `baselines`').
//! **Main types:** [`SceneFeatures`], [`JiangModel`], [`TrainSettings`], [`JiangPlacer`],
//! [`CandidateSampler`], [`JiangError`].
//!
//! Frames: the query's clouds are in the world frame (z up, table top near the support cloud's
//! lowest point); a placement `T` moves the observed object (placed point = `T` · observed point).

use super::{PlacementError, PlacementQuery, Placer, ScoredPlacement};
use crate::geometry::{Frame, PointCloud, PointIndex, Pose, estimate_normals, resample_to};
use crate::seed::Rng;
use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Object points used for the features (the first points of the cloud's FPS order).
pub const OBJECT_POINTS: usize = 256;
/// Support points used for the features.
pub const SUPPORT_POINTS: usize = 1024;
/// Cell of the support height map, m.
pub const HEIGHT_CELL: f64 = 0.005;
/// Candidates scored per query by [`JiangPlacer`] (the paper's 128).
pub const CANDIDATES: usize = 128;

/// The `format` field of the model file.
pub const MODEL_FORMAT: &str = "regrasp-jiang-svm";
/// The `version` field of the model file.
pub const MODEL_VERSION: u32 = 1;

/// The features, in order (lengths m; `gap` = object point height above the support surface
/// below it, from the support's height map, or above the floor where the map is empty).
pub const FEATURE_NAMES: [&str; 33] = [
    "gap_min",
    "gap_q05",
    "gap_q25",
    "gap_q50",
    "frac_gap_below_-10mm",
    "frac_gap_below_-3mm",
    "frac_gap_within_5mm",
    "frac_gap_within_10mm",
    "frac_gap_10_30mm",
    "frac_gap_30_100mm",
    "frac_gap_above_100mm",
    "log1p_support_points_within_5mm",
    "log1p_support_points_within_10mm",
    "contact_spread_major",
    "contact_spread_minor",
    "centre_inside_contact_hull",
    "centre_hull_margin",
    "log_contact_hull_area",
    "centre_height_above_contacts",
    "object_extent_z",
    "object_extent_xy",
    "axis1_cos_to_gravity",
    "axis2_cos_to_gravity",
    "axis3_cos_to_gravity",
    "support_normal_z_mean_near",
    "support_normal_z_min_near",
    "frac_support_normals_up_near",
    "frac_object_over_support",
    "object_min_z_above_support_top",
    "centre_xy_distance_to_support_centre",
    "frac_contacts_on_support",
    "contact_height_std",
    "centre_height_above_floor",
];

/// Number of features.
pub const NUM_FEATURES: usize = FEATURE_NAMES.len();

/// Why the Jiang et al. baseline failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JiangError {
    /// The model file could not be read or written.
    #[error("cannot {action} {}", path.display())]
    Io {
        /// `read` or `write`.
        action: &'static str,
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The model file is not valid JSON of the expected structure.
    #[error("{}: invalid model JSON", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: serde_json::Error,
    },
    /// A field of the model file has a wrong value.
    #[error("{}: field `{field}` is {found}, expected {expected}", path.display())]
    BadField {
        /// The file.
        path: PathBuf,
        /// The field (dotted path, with an index where it applies).
        field: String,
        /// What was found.
        found: String,
        /// What was expected.
        expected: String,
    },
    /// Training got unusable data.
    #[error("training data: {what}")]
    TrainingData {
        /// What was wrong.
        what: String,
    },
    /// The SVM solver failed.
    #[error("svm training failed")]
    Svm {
        /// The cause.
        #[source]
        source: linfa_svm::SvmError,
    },
    /// The Platt calibration failed.
    #[error("platt calibration failed: {reason}")]
    Platt {
        /// The cause, as linfa reports it.
        reason: String,
    },
}

/// The per-query part of the features: the sampled clouds, the support's kd-tree, normals and
/// height map. Build once per query, then call [`SceneFeatures::features`] per placement.
pub struct SceneFeatures {
    object: Vec<Point3<f64>>,
    object_centre: Point3<f64>,
    object_axes: [Vector3<f64>; 3],
    support: Vec<Point3<f32>>,
    support_normals_z: Vec<f32>,
    index: PointIndex,
    heights: HashMap<(i64, i64), f64>,
    floor: f64,
    support_top: f64,
    support_centre: Point2<f64>,
}

fn cell_of(x: f64, y: f64) -> (i64, i64) {
    ((x / HEIGHT_CELL).floor() as i64, (y / HEIGHT_CELL).floor() as i64)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// 2-D convex hull (Andrew's monotone chain), counter-clockwise, no collinear points.
fn convex_hull(mut pts: Vec<Point2<f64>>) -> Vec<Point2<f64>> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>| (a - o).perp(&(b - o));
    let chain = |it: &mut dyn Iterator<Item = &Point2<f64>>| {
        let mut h: Vec<Point2<f64>> = Vec::new();
        for p in it {
            while h.len() >= 2 && cross(&h[h.len() - 2], &h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(*p);
        }
        h.pop();
        h
    };
    let mut hull = chain(&mut pts.iter());
    hull.extend(chain(&mut pts.iter().rev()));
    hull
}

/// Signed distance of `p` to a counter-clockwise hull's boundary (positive inside) and its area.
fn hull_margin_area(hull: &[Point2<f64>], p: &Point2<f64>) -> (f64, f64) {
    if hull.len() < 3 {
        let d = hull.iter().map(|h| (h - p).norm()).fold(f64::INFINITY, f64::min);
        return (if d.is_finite() { -d } else { -0.1 }, 0.0);
    }
    let mut margin = f64::INFINITY;
    let mut area = 0.0;
    let mut outside = f64::INFINITY;
    let mut inside = true;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let e = b - a;
        area += a.coords.perp(&b.coords) / 2.0;
        let len = e.norm().max(1e-12);
        let signed = e.perp(&(p - a)) / len;
        margin = margin.min(signed);
        if signed < 0.0 {
            inside = false;
        }
        let t = ((p - a).dot(&e) / (len * len)).clamp(0.0, 1.0);
        outside = outside.min((a + e * t - p).norm());
    }
    (if inside { margin } else { -outside }, area)
}

fn principal_axes(points: &[Point3<f64>], centre: &Point3<f64>) -> [Vector3<f64>; 3] {
    let cov = points.iter().fold(Matrix3::zeros(), |c, p| {
        let d = p - centre;
        c + d * d.transpose()
    });
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    order.map(|i| eig.eigenvectors.column(i).into_owned())
}

impl SceneFeatures {
    /// Prepares a query; fails when a cloud is empty.
    pub fn new(query: &PlacementQuery) -> Result<SceneFeatures, PlacementError> {
        if query.object.is_empty() {
            return Err(PlacementError::EmptyCloud { which: "object" });
        }
        if query.support.is_empty() {
            return Err(PlacementError::EmptyCloud { which: "support" });
        }
        let object: Vec<Point3<f64>> = resample_to(&query.object.points, OBJECT_POINTS)
            .iter()
            .map(|p| p.cast::<f64>())
            .collect();
        let object_centre = Point3::from(object.iter().map(|p| p.coords).sum::<Vector3<f64>>() / object.len() as f64);
        let object_axes = principal_axes(&object, &object_centre);
        let support = if query.support.len() > SUPPORT_POINTS {
            resample_to(&query.support.points, SUPPORT_POINTS)
        } else {
            query.support.points.clone()
        };
        let n = support.len() as f64;
        let sc = support
            .iter()
            .fold(Vector3::<f64>::zeros(), |s, p| s + p.coords.cast::<f64>())
            / n;
        let mut cloud = PointCloud::new(Frame::world(), support.clone());
        estimate_normals(
            &mut cloud,
            12,
            &Point3::new(sc.x as f32, sc.y as f32, sc.z as f32 + 1.0),
        );
        let support_normals_z = cloud
            .normals
            .map(|ns| ns.iter().map(|v| v.z).collect())
            .unwrap_or_else(|| vec![1.0; support.len()]);
        let floor = support.iter().map(|p| p.z as f64).fold(f64::INFINITY, f64::min);
        let support_top = support.iter().map(|p| p.z as f64).fold(f64::NEG_INFINITY, f64::max);
        let mut raw: HashMap<(i64, i64), f64> = HashMap::new();
        for p in &support {
            let h = raw.entry(cell_of(p.x as f64, p.y as f64)).or_insert(f64::NEG_INFINITY);
            *h = h.max(p.z as f64);
        }
        // Close one-cell holes: a cell's height is the highest of its 3 × 3 neighbourhood.
        let mut heights = HashMap::with_capacity(raw.len() * 3);
        for &(cx, cy) in raw.keys() {
            for dx in -1..=1 {
                for dy in -1..=1 {
                    let key = (cx + dx, cy + dy);
                    if heights.contains_key(&key) {
                        continue;
                    }
                    let mut h = f64::NEG_INFINITY;
                    for ex in -1..=1 {
                        for ey in -1..=1 {
                            if let Some(v) = raw.get(&(key.0 + ex, key.1 + ey)) {
                                h = h.max(*v);
                            }
                        }
                    }
                    heights.insert(key, h);
                }
            }
        }
        Ok(SceneFeatures {
            index: PointIndex::new(&support),
            object,
            object_centre,
            object_axes,
            support,
            support_normals_z,
            heights,
            floor,
            support_top,
            support_centre: Point2::new(sc.x, sc.y),
        })
    }

    fn surface_below(&self, x: f64, y: f64) -> (f64, bool) {
        match self.heights.get(&cell_of(x, y)) {
            Some(&h) if h > self.floor + 0.005 => (h, true),
            Some(&h) => (h.max(self.floor), false),
            None => (self.floor, false),
        }
    }

    /// The raw (not standardised) features of placement `T`, in [`FEATURE_NAMES`] order.
    pub fn features(&self, placement: &Pose) -> [f64; NUM_FEATURES] {
        let q: Vec<Point3<f64>> = self.object.iter().map(|p| placement * p).collect();
        let centre = placement * self.object_centre;
        let n = q.len() as f64;
        let mut gaps = Vec::with_capacity(q.len());
        let mut over_support = 0usize;
        let mut contacts: Vec<(Point3<f64>, bool)> = Vec::new();
        for p in &q {
            let (h, on_support) = self.surface_below(p.x, p.y);
            let d = p.z - h;
            gaps.push(d);
            if self.heights.contains_key(&cell_of(p.x, p.y)) {
                over_support += 1;
            }
            if d <= 0.01 {
                contacts.push((*p, on_support));
            }
        }
        let frac = |f: &dyn Fn(f64) -> bool| gaps.iter().filter(|&&d| f(d)).count() as f64 / n;
        let mut sorted = gaps.clone();
        sorted.sort_by(f64::total_cmp);

        let mut near5 = vec![false; self.support.len()];
        let mut near10 = vec![false; self.support.len()];
        for p in &q {
            let pf = Point3::new(p.x as f32, p.y as f32, p.z as f32);
            for i in self.index.within(&pf, 0.01) {
                near10[i] = true;
                if (self.support[i] - pf).norm() <= 0.005 {
                    near5[i] = true;
                }
            }
        }
        let count5 = near5.iter().filter(|&&b| b).count();
        let near_nz: Vec<f64> = near10
            .iter()
            .zip(&self.support_normals_z)
            .filter(|(b, _)| **b)
            .map(|(_, z)| *z as f64)
            .collect();

        let cxy: Vec<Point2<f64>> = contacts.iter().map(|(p, _)| Point2::new(p.x, p.y)).collect();
        let (spread_major, spread_minor) = if cxy.len() >= 2 {
            let m = cxy.iter().map(|p| p.coords).sum::<nalgebra::Vector2<f64>>() / cxy.len() as f64;
            let cov = cxy.iter().fold(Matrix2::zeros(), |c, p| {
                let d = p.coords - m;
                c + d * d.transpose()
            }) / cxy.len() as f64;
            let e = cov.symmetric_eigen().eigenvalues;
            (e.max().max(0.0).sqrt(), e.min().max(0.0).sqrt())
        } else {
            (0.0, 0.0)
        };
        let hull = convex_hull(cxy);
        let (margin, area) = hull_margin_area(&hull, &Point2::new(centre.x, centre.y));
        let min_z = q.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let max_z = q.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let (mut lo, mut hi) = (
            Point2::new(f64::INFINITY, f64::INFINITY),
            Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for p in &q {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
        let contact_z: Vec<f64> = contacts.iter().map(|(p, _)| p.z).collect();
        let (cz_mean, cz_std) = if contact_z.is_empty() {
            (min_z, 0.0)
        } else {
            let m = contact_z.iter().sum::<f64>() / contact_z.len() as f64;
            let v = contact_z.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / contact_z.len() as f64;
            (m, v.sqrt())
        };
        let axes = self.object_axes.map(|a| (placement.rotation * a).z.abs());
        [
            sorted[0],
            quantile(&sorted, 0.05),
            quantile(&sorted, 0.25),
            quantile(&sorted, 0.5),
            frac(&|d| d < -0.01),
            frac(&|d| d < -0.003),
            frac(&|d| d.abs() <= 0.005),
            frac(&|d| d.abs() <= 0.01),
            frac(&|d| d > 0.01 && d <= 0.03),
            frac(&|d| d > 0.03 && d <= 0.1),
            frac(&|d| d > 0.1),
            (count5 as f64).ln_1p(),
            (near_nz.len() as f64).ln_1p(),
            spread_major,
            spread_minor,
            if margin > 0.0 { 1.0 } else { 0.0 },
            margin.clamp(-0.1, 0.1),
            (area + 1e-6).ln(),
            centre.z - cz_mean,
            max_z - min_z,
            (hi - lo).norm(),
            axes[0],
            axes[1],
            axes[2],
            if near_nz.is_empty() {
                0.0
            } else {
                near_nz.iter().sum::<f64>() / near_nz.len() as f64
            },
            near_nz.iter().copied().fold(f64::INFINITY, f64::min).clamp(-1.0, 1.0)
                * f64::from(u8::from(!near_nz.is_empty())),
            if near_nz.is_empty() {
                0.0
            } else {
                near_nz.iter().filter(|&&z| z > 0.9).count() as f64 / near_nz.len() as f64
            },
            over_support as f64 / n,
            (min_z - self.support_top).clamp(-0.3, 0.3),
            (Point2::new(centre.x, centre.y) - self.support_centre).norm(),
            if contacts.is_empty() {
                0.0
            } else {
                contacts.iter().filter(|(_, s)| *s).count() as f64 / contacts.len() as f64
            },
            cz_std,
            (centre.z - self.floor).clamp(-0.3, 0.3),
        ]
    }
}

/// The SVM's kernel.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum SvmKernel {
    /// `k(x, y) = exp(−|x − y|² / eps)` (linfa's parameterisation; gamma = 1 / eps).
    Gaussian {
        /// The kernel width.
        eps: f64,
    },
}

/// The trained classifier: standardisation, support vectors and the Platt logistic.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JiangModel {
    /// [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`].
    pub version: u32,
    /// Feature names, must equal [`FEATURE_NAMES`].
    pub feature_names: Vec<String>,
    /// Mean of each raw feature over the training samples.
    pub mean: Vec<f64>,
    /// Standard deviation of each raw feature (≥ 1e-9).
    pub std: Vec<f64>,
    /// The kernel.
    pub kernel: SvmKernel,
    /// Support vectors, standardised features (stored as f32).
    pub support_vectors: Vec<Vec<f32>>,
    /// Signed dual coefficient (α·y) of each support vector.
    pub coefficients: Vec<f64>,
    /// Offset: decision = Σ coefficientᵢ k(svᵢ, x) − rho.
    pub rho: f64,
    /// Platt logistic: P(stable) = 1 / (1 + exp(platt_a · decision + platt_b)).
    pub platt_a: f64,
    /// See `platt_a`.
    pub platt_b: f64,
    /// How it was trained (data, counts, seed, hyper-parameters, validation figures).
    pub training: serde_json::Value,
}

impl JiangModel {
    /// The standardised features.
    pub fn standardise(&self, raw: &[f64; NUM_FEATURES]) -> [f64; NUM_FEATURES] {
        let mut out = [0.0; NUM_FEATURES];
        for i in 0..NUM_FEATURES {
            out[i] = (raw[i] - self.mean[i]) / self.std[i];
        }
        out
    }

    /// The SVM decision value of raw features (positive: stable).
    pub fn decision(&self, raw: &[f64; NUM_FEATURES]) -> f64 {
        let x = self.standardise(raw);
        let SvmKernel::Gaussian { eps } = self.kernel;
        let sum: f64 = self
            .support_vectors
            .iter()
            .zip(&self.coefficients)
            .map(|(sv, c)| {
                let d2: f64 = sv.iter().zip(&x).map(|(a, b)| (*a as f64 - b).powi(2)).sum();
                c * (-d2 / eps).exp()
            })
            .sum();
        sum - self.rho
    }

    /// The Platt probability of a decision value.
    pub fn probability_of_decision(&self, decision: f64) -> f64 {
        let f = self.platt_a * decision + self.platt_b;
        if f >= 0.0 {
            (-f).exp() / (1.0 + (-f).exp())
        } else {
            1.0 / (1.0 + f.exp())
        }
    }

    /// The stable probability of raw features.
    pub fn probability(&self, raw: &[f64; NUM_FEATURES]) -> f64 {
        self.probability_of_decision(self.decision(raw))
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// Writes the model file.
    pub fn save(&self, path: &Path) -> Result<(), JiangError> {
        std::fs::write(path, self.to_json()).map_err(|source| JiangError::Io {
            action: "write",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads and validates a model file.
    pub fn load(path: &Path) -> Result<JiangModel, JiangError> {
        let text = std::fs::read_to_string(path).map_err(|source| JiangError::Io {
            action: "read",
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// Parses and validates model JSON (`path` names the file in errors).
    pub fn from_json(text: &str, path: &Path) -> Result<JiangModel, JiangError> {
        let m: JiangModel = serde_json::from_str(text).map_err(|source| JiangError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        m.validate(path)?;
        Ok(m)
    }

    fn validate(&self, path: &Path) -> Result<(), JiangError> {
        let bad = |field: String, found: String, expected: &str| {
            Err(JiangError::BadField {
                path: path.to_path_buf(),
                field,
                found,
                expected: expected.into(),
            })
        };
        if self.format != MODEL_FORMAT {
            return bad("format".into(), format!("`{}`", self.format), MODEL_FORMAT);
        }
        if self.version != MODEL_VERSION {
            return bad("version".into(), self.version.to_string(), "1");
        }
        if self.feature_names.len() != NUM_FEATURES || self.feature_names.iter().zip(FEATURE_NAMES).any(|(a, b)| a != b)
        {
            let first = (0..NUM_FEATURES.max(self.feature_names.len()))
                .find(|&i| self.feature_names.get(i).map(String::as_str) != FEATURE_NAMES.get(i).copied())
                .unwrap_or(0);
            return bad(
                format!("feature_names[{first}]"),
                format!("{:?}", self.feature_names.get(first)),
                FEATURE_NAMES
                    .get(first)
                    .copied()
                    .unwrap_or("no entry (too many features)"),
            );
        }
        for (name, v) in [("mean", &self.mean), ("std", &self.std)] {
            if v.len() != NUM_FEATURES {
                return bad(name.to_string(), format!("{} values", v.len()), "one per feature (33)");
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite() || (name == "std" && *x < 1e-9)) {
                return bad(format!("{name}[{i}]"), v[i].to_string(), "a finite number (std ≥ 1e-9)");
            }
        }
        let SvmKernel::Gaussian { eps } = self.kernel;
        if !(eps.is_finite() && eps > 0.0) {
            return bad("kernel.eps".into(), eps.to_string(), "a positive finite number");
        }
        if self.support_vectors.is_empty() {
            return bad("support_vectors".into(), "empty".into(), "at least one support vector");
        }
        if self.coefficients.len() != self.support_vectors.len() {
            return bad(
                "coefficients".into(),
                format!("{} values", self.coefficients.len()),
                "one per support vector",
            );
        }
        for (i, sv) in self.support_vectors.iter().enumerate() {
            if sv.len() != NUM_FEATURES {
                return bad(
                    format!("support_vectors[{i}]"),
                    format!("{} values", sv.len()),
                    "33 values",
                );
            }
            if let Some(j) = sv.iter().position(|x| !x.is_finite()) {
                return bad(
                    format!("support_vectors[{i}][{j}]"),
                    sv[j].to_string(),
                    "a finite number",
                );
            }
        }
        if let Some(i) = self.coefficients.iter().position(|x| !x.is_finite()) {
            return bad(
                format!("coefficients[{i}]"),
                self.coefficients[i].to_string(),
                "a finite number",
            );
        }
        for (name, v) in [("rho", self.rho), ("platt_a", self.platt_a), ("platt_b", self.platt_b)] {
            if !v.is_finite() {
                return bad(name.into(), v.to_string(), "a finite number");
            }
        }
        Ok(())
    }
}

/// One labelled training sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Raw features.
    pub features: [f64; NUM_FEATURES],
    /// The robust stability label.
    pub stable: bool,
}

/// Hyper-parameters of [`train`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainSettings {
    /// SVM box constraint C (both classes).
    pub c: f64,
    /// Gaussian kernel width `eps` (linfa: exp(−d²/eps)); `None`: the number of features.
    pub eps: Option<f64>,
    /// Solver tolerance.
    pub tolerance: f64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            c: 1.0,
            eps: None,
            tolerance: 1e-3,
        }
    }
}

/// Trains the SVM on `svm` samples and fits the Platt logistic on the separate `calibration`
/// samples (decision values of the stored, f32-rounded model). `training` is recorded as is.
pub fn train(
    svm: &[Sample],
    calibration: &[Sample],
    settings: &TrainSettings,
    training: serde_json::Value,
) -> Result<JiangModel, JiangError> {
    use linfa::prelude::*;
    let both = |s: &[Sample]| {
        (
            s.iter().filter(|x| x.stable).count(),
            s.iter().filter(|x| !x.stable).count(),
        )
    };
    for (what, set) in [("svm", svm), ("calibration", calibration)] {
        let (pos, neg) = both(set);
        if pos == 0 || neg == 0 {
            return Err(JiangError::TrainingData {
                what: format!("the {what} set has {pos} stable and {neg} unstable samples, expected both classes"),
            });
        }
    }
    if let Some(s) = svm
        .iter()
        .chain(calibration)
        .find(|s| s.features.iter().any(|v| !v.is_finite()))
    {
        return Err(JiangError::TrainingData {
            what: format!("a sample has a non-finite feature: {:?}", s.features),
        });
    }
    let n = svm.len() as f64;
    let mut mean = vec![0.0; NUM_FEATURES];
    let mut std = vec![0.0; NUM_FEATURES];
    for s in svm {
        for (m, f) in mean.iter_mut().zip(&s.features) {
            *m += f / n;
        }
    }
    for s in svm {
        for ((v, f), m) in std.iter_mut().zip(&s.features).zip(&mean) {
            *v += (f - m).powi(2) / n;
        }
    }
    let std: Vec<f64> = std.iter().map(|v| v.sqrt().max(1e-9)).collect();
    let eps = settings.eps.unwrap_or(NUM_FEATURES as f64);
    let mut records = ndarray::Array2::<f64>::zeros((svm.len(), NUM_FEATURES));
    for (r, s) in svm.iter().enumerate() {
        for (i, ((f, m), sd)) in s.features.iter().zip(&mean).zip(&std).enumerate() {
            records[(r, i)] = (f - m) / sd;
        }
    }
    let targets = ndarray::Array1::from_iter(svm.iter().map(|s| s.stable));
    let dataset = linfa::Dataset::new(records.clone(), targets);
    let fitted = linfa_svm::Svm::<f64, bool>::params()
        .pos_neg_weights(settings.c, settings.c)
        .gaussian_kernel(eps)
        .eps(settings.tolerance)
        .fit(&dataset)
        .map_err(|source| JiangError::Svm { source })?;
    let threshold = 100.0 * f64::EPSILON;
    let mut support_vectors = Vec::new();
    let mut coefficients = Vec::new();
    for (row, a) in records.outer_iter().zip(&fitted.alpha) {
        if a.abs() > threshold {
            support_vectors.push(row.iter().map(|v| *v as f32).collect::<Vec<f32>>());
            coefficients.push(*a);
        }
    }
    let mut model = JiangModel {
        format: MODEL_FORMAT.into(),
        version: MODEL_VERSION,
        feature_names: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
        mean,
        std,
        kernel: SvmKernel::Gaussian { eps },
        support_vectors,
        coefficients,
        rho: fitted.rho,
        platt_a: 0.0,
        platt_b: 0.0,
        training,
    };
    // The reconstruction must agree with linfa's own decision function (up to the f32 rounding
    // of the stored support vectors).
    for (row, s) in records.outer_iter().zip(svm).take(20) {
        let theirs = fitted.weighted_sum(&row) - fitted.rho;
        let ours = model.decision(&s.features);
        if (theirs - ours).abs() > 1e-3 * (1.0 + theirs.abs()) {
            return Err(JiangError::TrainingData {
                what: format!("support-vector export disagrees with linfa: {ours} vs {theirs}"),
            });
        }
    }
    let decisions = ndarray::Array1::from_iter(calibration.iter().map(|s| model.decision(&s.features)));
    let labels = ndarray::Array1::from_iter(calibration.iter().map(|s| s.stable));
    let params = linfa::composing::platt_scaling::PlattParams::<f64, ()>::default()
        .check()
        .map_err(|e| JiangError::Platt { reason: e.to_string() })?;
    let (a, b) = linfa::composing::platt_scaling::platt_newton_method(decisions.view(), labels.view(), &params)
        .map_err(|e| JiangError::Platt { reason: e.to_string() })?;
    model.platt_a = a;
    model.platt_b = b;
    Ok(model)
}

/// Where the candidates scored by [`JiangPlacer`] come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CandidateSampler {
    /// The Random baseline's poses (`baselines::random_candidates`).
    Random,
    /// The paper's heuristic sampler (`baselines::heuristic_candidates`).
    Heuristic,
}

/// The Jiang et al. baseline: [`CANDIDATES`] candidates scored by the SVM; `place(n)` returns
/// the `n` best-scored (all of them, in sampling order, when `n ≥` [`CANDIDATES`]).
pub struct JiangPlacer {
    /// The classifier.
    pub model: JiangModel,
    /// The candidate sampler.
    pub candidates: CandidateSampler,
}

impl JiangPlacer {
    /// Scores given world-frame placements of the query's object.
    pub fn score(&self, query: &PlacementQuery, placements: &[Pose]) -> Result<Vec<ScoredPlacement>, PlacementError> {
        let scene = SceneFeatures::new(query)?;
        Ok(placements
            .iter()
            .map(|p| ScoredPlacement {
                placement: *p,
                score: self.model.probability(&scene.features(p)),
            })
            .collect())
    }
}

impl Placer for JiangPlacer {
    fn name(&self) -> &'static str {
        match self.candidates {
            CandidateSampler::Random => "jiang",
            CandidateSampler::Heuristic => "heuristic",
        }
    }

    fn place(&self, query: &PlacementQuery, n: usize, rng: &mut Rng) -> Result<Vec<ScoredPlacement>, PlacementError> {
        super::baselines::check_query(query)?;
        let m = n.max(CANDIDATES);
        let poses = match self.candidates {
            CandidateSampler::Random => super::baselines::random_candidates(query, m, rng),
            CandidateSampler::Heuristic => super::baselines::heuristic_candidates(query, m, rng),
        };
        let mut scored = self.score(query, &poses)?;
        if n < scored.len() {
            // Keep the n best (stable order among equal scores).
            let mut order: Vec<usize> = (0..scored.len()).collect();
            order.sort_by(|&a, &b| scored[b].score.total_cmp(&scored[a].score).then(a.cmp(&b)));
            order.truncate(n);
            order.sort_unstable();
            scored = order.into_iter().map(|i| scored[i].clone()).collect();
        }
        Ok(scored)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_margin_is_positive_inside_and_negative_outside() {
        let sq = convex_hull(vec![
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
            Point2::new(0.5, 0.5),
        ]);
        assert_eq!(sq.len(), 4);
        let (m, a) = hull_margin_area(&sq, &Point2::new(0.5, 0.25));
        assert!((m - 0.25).abs() < 1e-12 && (a - 1.0).abs() < 1e-12, "{m} {a}");
        let (m, _) = hull_margin_area(&sq, &Point2::new(2.0, 0.5));
        assert!((m + 1.0).abs() < 1e-12, "{m}");
    }

    fn slab(z0: f32, half: f32, step: f32) -> Vec<Point3<f32>> {
        let k = (2.0 * half / step) as i32;
        let mut pts = Vec::new();
        for i in 0..=k {
            for j in 0..=k {
                pts.push(Point3::new(-half + i as f32 * step, -half + j as f32 * step, z0));
            }
        }
        pts
    }

    #[test]
    fn features_separate_resting_floating_and_penetrating() {
        // A flat 4 cm plate on a 20 cm floor patch.
        let query = PlacementQuery {
            object: PointCloud::new(Frame::world(), slab(0.0, 0.02, 0.002)),
            support: PointCloud::new(Frame::world(), slab(0.0, 0.1, 0.005)),
        };
        let s = SceneFeatures::new(&query).unwrap();
        let idx = |name: &str| FEATURE_NAMES.iter().position(|n| *n == name).unwrap();
        let rest = s.features(&Pose::translation(0.0, 0.0, 0.001));
        let high = s.features(&Pose::translation(0.0, 0.0, 0.2));
        let sunk = s.features(&Pose::translation(0.0, 0.0, -0.02));
        assert!(rest[idx("frac_gap_within_5mm")] > 0.9);
        assert_eq!(rest[idx("centre_inside_contact_hull")], 1.0);
        assert!(high[idx("frac_gap_above_100mm")] > 0.9 && high[idx("frac_gap_within_5mm")] == 0.0);
        assert!(sunk[idx("gap_min")] < -0.015 && sunk[idx("frac_gap_below_-10mm")] > 0.9);
        assert!(rest[idx("support_normal_z_mean_near")] > 0.9);
        assert!(rest.iter().chain(&high).chain(&sunk).all(|v| v.is_finite()));
    }

    fn toy_samples(n: usize, seed: u64) -> Vec<Sample> {
        use rand::Rng as _;
        let mut rng = crate::seed::rng(seed, "toy", 0);
        (0..n)
            .map(|_| {
                let mut f = [0.0; NUM_FEATURES];
                for v in f.iter_mut() {
                    *v = rng.random_range(-1.0..1.0);
                }
                Sample {
                    stable: f[0] + 0.5 * f[1] > 0.0,
                    features: f,
                }
            })
            .collect()
    }

    #[test]
    fn trained_model_round_trips_and_classifies_a_separable_rule() {
        let train_set = toy_samples(300, 1);
        let cal = toy_samples(200, 2);
        let model = train(
            &train_set,
            &cal,
            &TrainSettings::default(),
            serde_json::json!({"toy": true}),
        )
        .unwrap();
        let test = toy_samples(200, 3);
        let correct = test
            .iter()
            .filter(|s| (model.probability(&s.features) > 0.5) == s.stable)
            .count();
        assert!(correct > 170, "{correct} / 200");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.json");
        model.save(&path).unwrap();
        let back = JiangModel::load(&path).unwrap();
        assert_eq!(
            back.probability(&test[0].features),
            model.probability(&test[0].features)
        );
        // A broken field is named.
        let mut v: serde_json::Value = serde_json::from_str(&model.to_json()).unwrap();
        v["std"][3] = serde_json::json!(0.0);
        let err = JiangModel::from_json(&v.to_string(), &path).unwrap_err().to_string();
        assert!(err.contains("std[3]") && err.contains("m.json"), "{err}");
        v["std"][3] = serde_json::json!(1.0);
        v["feature_names"][0] = serde_json::json!("other");
        let err = JiangModel::from_json(&v.to_string(), &path).unwrap_err().to_string();
        assert!(err.contains("feature_names[0]"), "{err}");
    }
}
