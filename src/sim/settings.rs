//! Validated settings of the physics stability judge: the rapier integration parameters, the
//! paper's drift thresholds, the rest rule, the simulated horizon and the robust-trial ranges.
//!
//! **Owns:** [`RawJudgeSettings`] (the TOML mirror, `deny_unknown_fields`) and its validation
//! into [`JudgeSettings`], the only form the judge accepts. **Must not touch:** rapier worlds,
//! shapes, the judging loop (see `sim::judge` and `sim::physics`).
//!
//! **Main types:** [`RawJudgeSettings`], [`JudgeSettings`], [`FrictionModel`], [`FrictionCombine`],
//! [`SettingsError`], [`FieldError`]. Every value, its default and the reason for it is in
//! `docs/physics.md`.

use crate::config_error::join;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Duration;

pub use crate::config_error::{FieldError, FieldValue};

/// Which friction constraints rapier solves for every contact manifold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrictionModel {
    /// One Coulomb friction constraint per contact point (accurate; the default).
    Coulomb,
    /// rapier's simplified model: one friction constraint per group of 4 contacts plus a twist
    /// constraint (faster, less accurate).
    Simplified,
}

/// How the friction coefficients of two touching bodies combine into the pair's coefficient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrictionCombine {
    /// μ = μ₁·μ₂, Bullet's rule (the default, so PyBullet can be given the same per-body values).
    Multiply,
    /// μ = (μ₁ + μ₂)/2, rapier's default rule.
    Average,
    /// μ = min(μ₁, μ₂).
    Min,
    /// μ = max(μ₁, μ₂).
    Max,
}

/// The judge settings as written in a TOML file (every field optional; missing fields take the
/// defaults of [`RawJudgeSettings::default`]). Turn it into [`JudgeSettings`] with
/// [`RawJudgeSettings::validate`]. Lengths in m, speeds in m/s and rad/s, times in s, angles in
/// degrees where the name ends in `_deg`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawJudgeSettings {
    /// Physics steps per simulated second (1/dt), Hz. Default 240; valid 60..=4000.
    pub steps_per_second: u32,
    /// rapier `num_solver_iterations`. Default 4; valid 1..=100.
    pub solver_iterations: u32,
    /// rapier `num_internal_pgs_iterations`. Default 1; valid 1..=50.
    pub internal_pgs_iterations: u32,
    /// rapier `num_internal_stabilization_iterations`. Default 1; valid 0..=50.
    pub stabilization_iterations: u32,
    /// Friction constraints per manifold. Default `coulomb`.
    pub friction_model: FrictionModel,
    /// rapier `length_unit`, m per unit of the world's typical object size. Default 0.1 (objects of
    /// 5-20 cm); valid 0.001..=10.
    pub length_unit: f64,
    /// Geometric slop, m (rapier `allowed_linear_error`). Default 0.0005; valid 0..=0.01.
    pub allowed_linear_error: f64,
    /// Distance below which speculative contacts are generated, m. Default 0.002; valid 0..=0.05,
    /// and above the landing step of the drop, `sqrt(2·9.81·drop_height)/steps_per_second`
    /// (1.85 mm for the defaults), since CCD is off.
    pub prediction_distance: f64,
    /// Largest speed at which penetrations are pushed out, m/s. Default 0.3; valid (0, 10].
    pub max_corrective_velocity: f64,
    /// Natural frequency of contacts between dynamic bodies, Hz. Default 30; valid (0, 1000].
    pub contact_natural_frequency: f64,
    /// Natural frequency of contacts with the fixed ground, Hz. Default 60; valid (0, 1000].
    pub ground_contact_natural_frequency: f64,
    /// Damping ratio of contacts. Default 10; valid [0, 100].
    pub contact_damping_ratio: f64,
    /// Whether rapier may reuse the contact points of a pair whose relative pose moved less than
    /// `contact_recycle_distance` since they were computed. Default true (it removes most of the
    /// contact jitter of resting sharp hulls; see docs/physics.md).
    pub contact_recycling: bool,
    /// Relative motion (translation plus rotation arc) below which contacts are recycled, m.
    /// Default 0.0005 (the slop); valid (0, 0.05].
    pub contact_recycle_distance: f64,
    /// Height the object is raised above the tested pose before release, m. Default 0.01 (the
    /// paper's); valid 0..=0.1.
    pub drop_height: f64,
    /// Deepest object–support or object–ground overlap accepted at the raised pose, m. Default
    /// 0.003; valid 0..=0.05.
    pub penetration_tolerance: f64,
    /// Object centre-of-mass drift that fails a pose, m. Default 0.03 (paper); valid (0, 1].
    pub object_max_translation: f64,
    /// Object rotation that fails a pose, degrees. Default 30 (paper); valid (0, 180].
    pub object_max_rotation_deg: f64,
    /// Support centre-of-mass drift that fails a pose, m. Default 0.02 (paper); valid (0, 1].
    pub support_max_translation: f64,
    /// Support rotation that fails a pose, degrees. Default 10 (paper); valid (0, 180].
    pub support_max_rotation_deg: f64,
    /// A body is quiet when its centre-of-mass speed is below this, m/s. Default 0.005 (paper);
    /// valid (0, 1].
    pub rest_linear_speed: f64,
    /// A body is quiet when its angular speed is below this, rad/s. Default 0.1 (paper); valid
    /// (0, 10].
    pub rest_angular_speed: f64,
    /// Simulated time both bodies must stay quiet in a row to end as stable, s. Default 0.25;
    /// valid (0, 10].
    pub rest_window: f64,
    /// Length of the rocking window checked at the horizon (see `Reason::Rocking`), s. Default 1;
    /// valid (0, horizon].
    pub rocking_window: f64,
    /// Centre-of-mass excursion allowed over the rocking window, m. Default 0.003; valid
    /// 0..=0.03, 0 turns the rocking rule off.
    pub rocking_max_translation: f64,
    /// Rotation allowed over the rocking window, degrees. Default 6; valid 0..=30.
    pub rocking_max_rotation_deg: f64,
    /// Simulated time after release at which an unsettled pose ends as `NotSettled`, s.
    /// Default 3; valid (0, 60], at least `rest_window`.
    pub horizon: f64,
    /// Simulated time the support alone gets to settle on the table, s. Default 2; valid (0, 60].
    pub support_settle_horizon: f64,
    /// Friction coefficient of the table. Default 0.7; valid 0..=5.
    pub friction_ground: f64,
    /// Friction coefficient of the support. Default 0.7; valid 0..=5.
    pub friction_support: f64,
    /// Friction coefficient of the object. Default 0.7; valid 0..=5.
    pub friction_object: f64,
    /// How two coefficients combine. Default `multiply` (so a pair gets 0.49).
    pub friction_combine: FrictionCombine,
    /// Restitution of every body. Default 0; valid 0..=1.
    pub restitution: f64,
    /// Linear velocity damping of the object and support, 1/s. Default 0.04 (PyBullet's default
    /// for URDF bodies, the paper's); valid 0..=10.
    pub linear_damping: f64,
    /// Angular velocity damping of the object and support, 1/s. Default 0.04 (PyBullet's);
    /// valid 0..=10.
    pub angular_damping: f64,
    /// Skin added around every collider, m (rapier `contact_skin`: contacts act at this distance,
    /// which steadies resting contacts between sharp hulls). Default 0; valid 0..=0.005.
    pub contact_skin: f64,
    /// Contact points closer than this at the end are reported in the verdict, m. Default 0.002;
    /// valid 0..=0.05.
    pub contact_report_distance: f64,
    /// Range of the per-trial factor on each body's friction coefficient. Default [0.8, 1.2].
    pub trial_friction_scale: [f64; 2],
    /// Range of the per-trial factor on each body's mass (its density). Default [0.9, 1.1].
    pub trial_mass_scale: [f64; 2],
    /// Speed of the push given to the object once it first comes to rest, m/s (horizontal,
    /// random direction). Default 0.01; valid 0..=1.
    pub trial_push_speed: f64,
    /// Angular speed of the same push, rad/s (random axis). Default 0.1; valid 0..=10.
    pub trial_push_angular_speed: f64,
}

impl Default for RawJudgeSettings {
    fn default() -> Self {
        Self {
            steps_per_second: 240,
            solver_iterations: 4,
            internal_pgs_iterations: 1,
            stabilization_iterations: 1,
            friction_model: FrictionModel::Coulomb,
            length_unit: 0.1,
            allowed_linear_error: 0.0005,
            prediction_distance: 0.002,
            max_corrective_velocity: 0.3,
            contact_natural_frequency: 30.0,
            ground_contact_natural_frequency: 60.0,
            contact_damping_ratio: 10.0,
            contact_recycling: true,
            contact_recycle_distance: 0.0005,
            drop_height: 0.01,
            penetration_tolerance: 0.003,
            object_max_translation: 0.03,
            object_max_rotation_deg: 30.0,
            support_max_translation: 0.02,
            support_max_rotation_deg: 10.0,
            rest_linear_speed: 0.005,
            rest_angular_speed: 0.1,
            rest_window: 0.25,
            rocking_window: 1.0,
            rocking_max_translation: 0.003,
            rocking_max_rotation_deg: 6.0,
            horizon: 3.0,
            support_settle_horizon: 2.0,
            friction_ground: 0.7,
            friction_support: 0.7,
            friction_object: 0.7,
            friction_combine: FrictionCombine::Multiply,
            restitution: 0.0,
            linear_damping: 0.04,
            angular_damping: 0.04,
            contact_skin: 0.0,
            contact_report_distance: 0.002,
            trial_friction_scale: [0.8, 1.2],
            trial_mass_scale: [0.9, 1.1],
            trial_push_speed: 0.01,
            trial_push_angular_speed: 0.1,
        }
    }
}

/// Where settings came from, for messages.
fn origin(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map_or_else(|| "judge settings".to_string(), |p| p.display().to_string())
}

/// Errors of the judge settings.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SettingsError {
    /// The settings file could not be read.
    #[error("cannot read judge settings {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid TOML for [`RawJudgeSettings`] (syntax, unknown field, wrong type).
    #[error("{path}: invalid judge settings")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error, with line and column.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// One or more fields are out of range; all of them are listed.
    #[error("{}: {}", origin(.path), join(.errors))]
    Invalid {
        /// The file, if the settings came from one.
        path: Option<PathBuf>,
        /// Every invalid field.
        errors: Vec<FieldError>,
    },
    /// Every field is in range, but an object dropped from `drop_height` would move farther in
    /// its last step before touching down than the contact-prediction distance, so (CCD being
    /// off) it could pass through a wall thinner than that step.
    #[error(
        "{}: drop_height = {drop_height} m with steps_per_second = {steps_per_second} moves \
         sqrt(2*9.81*drop_height)/steps_per_second = {step_travel} m per step, expected less than \
         prediction_distance = {prediction_distance} m (CCD is off: a faster drop can tunnel through \
         thin walls; lower drop_height, raise steps_per_second or prediction_distance)",
        origin(.path)
    )]
    DropTunnels {
        /// The file, if the settings came from one.
        path: Option<PathBuf>,
        /// The drop height, m.
        drop_height: f64,
        /// Physics steps per second, Hz.
        steps_per_second: u32,
        /// The contact-prediction distance, m (rapier's `prediction_distance()`: the normalised
        /// value times `length_unit`, i.e. this field itself).
        prediction_distance: f64,
        /// The distance moved in one step at the speed reached after falling `drop_height`, m.
        step_travel: f64,
    },
}

/// Gravity of the judge's world, m/s² (along −z; see `sim::physics`).
pub(crate) const GRAVITY: f64 = 9.81;

/// The distance, m, an object dropped from `drop_height` (m) moves in one step of `1 /
/// steps_per_second` s at the speed it reaches when it lands, `sqrt(2·g·drop_height)`.
pub fn drop_step_travel(drop_height: f64, steps_per_second: u32) -> f64 {
    (2.0 * GRAVITY * drop_height).sqrt() / steps_per_second as f64
}

/// Validated judge settings; build them with [`RawJudgeSettings::validate`] or take
/// [`JudgeSettings::default`]. Field meanings as in [`RawJudgeSettings`]; angles here are in rad.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub struct JudgeSettings {
    raw: RawJudgeSettings,
}

impl Default for JudgeSettings {
    fn default() -> Self {
        RawJudgeSettings::default()
            .validate(None)
            .expect("the default judge settings are valid")
    }
}

/// Collects range checks.
struct Checker {
    errors: Vec<FieldError>,
}

impl Checker {
    fn check(&mut self, field: &'static str, value: f64, ok: bool, expected: &'static str) {
        if !ok || !value.is_finite() {
            self.errors.push(FieldError::new(field, value, expected));
        }
    }
    fn closed(&mut self, field: &'static str, value: f64, lo: f64, hi: f64, expected: &'static str) {
        self.check(field, value, (lo..=hi).contains(&value), expected);
    }
    fn open_closed(&mut self, field: &'static str, value: f64, lo: f64, hi: f64, expected: &'static str) {
        self.check(field, value, value > lo && value <= hi, expected);
    }
    fn range(&mut self, field: [&'static str; 2], value: [f64; 2], lo: f64, hi: f64, expected: &'static str) {
        self.closed(field[0], value[0], lo, hi, expected);
        self.check(field[1], value[1], value[1] >= value[0] && value[1] <= hi, expected);
    }
}

impl RawJudgeSettings {
    /// Checks every field and returns the validated settings, or every out-of-range field at once.
    /// `path` only names the source in errors.
    pub fn validate(self, path: Option<&Path>) -> Result<JudgeSettings, SettingsError> {
        let r = &self;
        let mut c = Checker { errors: Vec::new() };
        c.closed(
            "steps_per_second",
            r.steps_per_second as f64,
            60.0,
            4000.0,
            "60 <= value <= 4000",
        );
        c.closed(
            "solver_iterations",
            r.solver_iterations as f64,
            1.0,
            100.0,
            "1 <= value <= 100",
        );
        c.closed(
            "internal_pgs_iterations",
            r.internal_pgs_iterations as f64,
            1.0,
            50.0,
            "1 <= value <= 50",
        );
        c.closed(
            "stabilization_iterations",
            r.stabilization_iterations as f64,
            0.0,
            50.0,
            "0 <= value <= 50",
        );
        c.closed("length_unit", r.length_unit, 0.001, 10.0, "0.001 <= value <= 10 m");
        c.closed(
            "allowed_linear_error",
            r.allowed_linear_error,
            0.0,
            0.01,
            "0 <= value <= 0.01 m",
        );
        c.closed(
            "prediction_distance",
            r.prediction_distance,
            0.0,
            0.05,
            "0 <= value <= 0.05 m",
        );
        c.open_closed(
            "max_corrective_velocity",
            r.max_corrective_velocity,
            0.0,
            10.0,
            "0 < value <= 10 m/s",
        );
        c.open_closed(
            "contact_natural_frequency",
            r.contact_natural_frequency,
            0.0,
            1000.0,
            "0 < value <= 1000 Hz",
        );
        c.open_closed(
            "ground_contact_natural_frequency",
            r.ground_contact_natural_frequency,
            0.0,
            1000.0,
            "0 < value <= 1000 Hz",
        );
        c.closed(
            "contact_damping_ratio",
            r.contact_damping_ratio,
            0.0,
            100.0,
            "0 <= value <= 100",
        );
        c.open_closed(
            "contact_recycle_distance",
            r.contact_recycle_distance,
            0.0,
            0.05,
            "0 < value <= 0.05 m",
        );
        c.closed("drop_height", r.drop_height, 0.0, 0.1, "0 <= value <= 0.1 m");
        c.closed(
            "penetration_tolerance",
            r.penetration_tolerance,
            0.0,
            0.05,
            "0 <= value <= 0.05 m",
        );
        c.open_closed(
            "object_max_translation",
            r.object_max_translation,
            0.0,
            1.0,
            "0 < value <= 1 m",
        );
        c.open_closed(
            "object_max_rotation_deg",
            r.object_max_rotation_deg,
            0.0,
            180.0,
            "0 < value <= 180 deg",
        );
        c.open_closed(
            "support_max_translation",
            r.support_max_translation,
            0.0,
            1.0,
            "0 < value <= 1 m",
        );
        c.open_closed(
            "support_max_rotation_deg",
            r.support_max_rotation_deg,
            0.0,
            180.0,
            "0 < value <= 180 deg",
        );
        c.open_closed("rest_linear_speed", r.rest_linear_speed, 0.0, 1.0, "0 < value <= 1 m/s");
        c.open_closed(
            "rest_angular_speed",
            r.rest_angular_speed,
            0.0,
            10.0,
            "0 < value <= 10 rad/s",
        );
        c.open_closed("rest_window", r.rest_window, 0.0, 10.0, "0 < value <= 10 s");
        c.check(
            "horizon",
            r.horizon,
            r.horizon > 0.0 && r.horizon <= 60.0 && r.horizon >= r.rest_window,
            "rest_window <= value <= 60 s",
        );
        c.check(
            "rocking_window",
            r.rocking_window,
            r.rocking_window > 0.0 && r.rocking_window <= r.horizon,
            "0 < value <= horizon",
        );
        c.closed(
            "rocking_max_translation",
            r.rocking_max_translation,
            0.0,
            0.03,
            "0 <= value <= 0.03 m",
        );
        c.closed(
            "rocking_max_rotation_deg",
            r.rocking_max_rotation_deg,
            0.0,
            30.0,
            "0 <= value <= 30 deg",
        );
        c.open_closed(
            "support_settle_horizon",
            r.support_settle_horizon,
            0.0,
            60.0,
            "0 < value <= 60 s",
        );
        c.closed("friction_ground", r.friction_ground, 0.0, 5.0, "0 <= value <= 5");
        c.closed("friction_support", r.friction_support, 0.0, 5.0, "0 <= value <= 5");
        c.closed("friction_object", r.friction_object, 0.0, 5.0, "0 <= value <= 5");
        c.closed("restitution", r.restitution, 0.0, 1.0, "0 <= value <= 1");
        c.closed("linear_damping", r.linear_damping, 0.0, 10.0, "0 <= value <= 10 1/s");
        c.closed("angular_damping", r.angular_damping, 0.0, 10.0, "0 <= value <= 10 1/s");
        c.closed("contact_skin", r.contact_skin, 0.0, 0.005, "0 <= value <= 0.005 m");
        c.closed(
            "contact_report_distance",
            r.contact_report_distance,
            0.0,
            0.05,
            "0 <= value <= 0.05 m",
        );
        c.range(
            ["trial_friction_scale[0]", "trial_friction_scale[1]"],
            r.trial_friction_scale,
            0.0,
            10.0,
            "0 <= [0] <= [1] <= 10",
        );
        c.range(
            ["trial_mass_scale[0]", "trial_mass_scale[1]"],
            r.trial_mass_scale,
            0.01,
            100.0,
            "0.01 <= [0] <= [1] <= 100",
        );
        c.closed("trial_push_speed", r.trial_push_speed, 0.0, 1.0, "0 <= value <= 1 m/s");
        c.closed(
            "trial_push_angular_speed",
            r.trial_push_angular_speed,
            0.0,
            10.0,
            "0 <= value <= 10 rad/s",
        );
        if !c.errors.is_empty() {
            return Err(SettingsError::Invalid {
                path: path.map(Path::to_path_buf),
                errors: c.errors,
            });
        }
        // Cross-field: the landing step must stay within the contact-prediction distance.
        let step_travel = drop_step_travel(r.drop_height, r.steps_per_second);
        if step_travel >= r.prediction_distance {
            return Err(SettingsError::DropTunnels {
                path: path.map(Path::to_path_buf),
                drop_height: r.drop_height,
                steps_per_second: r.steps_per_second,
                prediction_distance: r.prediction_distance,
                step_travel,
            });
        }
        Ok(JudgeSettings { raw: self })
    }
}

impl JudgeSettings {
    /// Reads and validates a TOML file of [`RawJudgeSettings`].
    pub fn load(path: &Path) -> Result<JudgeSettings, SettingsError> {
        let text = std::fs::read_to_string(path).map_err(|source| SettingsError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml(&text, Some(path))
    }

    /// Parses and validates TOML text; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: Option<&Path>) -> Result<JudgeSettings, SettingsError> {
        let raw: RawJudgeSettings = toml::from_str(text).map_err(|e| SettingsError::Parse {
            path: path.map_or_else(|| PathBuf::from("<judge settings>"), Path::to_path_buf),
            source: Box::new(e),
        })?;
        raw.validate(path)
    }

    /// The raw values these settings were validated from (to log, or to edit and re-validate).
    pub fn raw(&self) -> &RawJudgeSettings {
        &self.raw
    }

    /// These settings releasing the object where it is (`drop_height` 0): a pose judged as a
    /// hand lets it go.
    pub fn without_drop(&self) -> JudgeSettings {
        let mut raw = self.raw.clone();
        raw.drop_height = 0.0;
        // Every other field keeps its validated value, and 0 is in drop_height's range.
        raw.validate(None).unwrap_or_else(|_| self.clone())
    }

    /// The settings as TOML text, loadable by [`JudgeSettings::from_toml`].
    pub fn to_toml(&self) -> String {
        toml::to_string(&self.raw).expect("judge settings always serialise to toml")
    }

    /// Physics steps per simulated second, Hz.
    pub fn steps_per_second(&self) -> u32 {
        self.raw.steps_per_second
    }

    /// The time step.
    pub fn dt(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.raw.steps_per_second as f64)
    }

    /// The number of whole steps covering `seconds` of simulated time (at least 1).
    pub(crate) fn steps_for(&self, seconds: f64) -> u32 {
        ((seconds * self.raw.steps_per_second as f64).ceil() as u32).max(1)
    }

    /// Steps of the rest window.
    pub fn rest_steps(&self) -> u32 {
        self.steps_for(self.raw.rest_window)
    }

    /// Steps of the horizon after release.
    pub fn horizon_steps(&self) -> u32 {
        self.steps_for(self.raw.horizon)
    }

    /// Steps of the support's own settling.
    pub fn support_settle_steps(&self) -> u32 {
        self.steps_for(self.raw.support_settle_horizon)
    }

    /// Object rotation limit, rad.
    pub fn object_max_rotation(&self) -> f64 {
        self.raw.object_max_rotation_deg.to_radians()
    }

    /// Support rotation limit, rad.
    pub fn support_max_rotation(&self) -> f64 {
        self.raw.support_max_rotation_deg.to_radians()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        let s = JudgeSettings::default();
        let back = JudgeSettings::from_toml(&s.to_toml(), None).unwrap();
        assert_eq!(s, back);
        assert_eq!(s.rest_steps(), 60);
        assert_eq!(s.horizon_steps(), 720);
    }

    #[test]
    fn every_bad_field_is_reported_with_value_and_range() {
        let text = "steps_per_second = 10\nrestitution = 1.5\ntrial_mass_scale = [1.2, 1.0]\n";
        let err = JudgeSettings::from_toml(text, Some(Path::new("judge.toml"))).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("judge.toml: "), "{msg}");
        assert!(
            msg.contains("steps_per_second = 10, expected 60 <= value <= 4000"),
            "{msg}"
        );
        assert!(msg.contains("restitution = 1.5"), "{msg}");
        assert!(msg.contains("trial_mass_scale[1] = 1"), "{msg}");
        match err {
            SettingsError::Invalid { errors, .. } => assert_eq!(errors.len(), 3),
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn a_drop_that_could_tunnel_is_rejected_naming_the_fields() {
        // Defaults: 0.443 m/s / 240 Hz = 1.85 mm < 2 mm.
        let d = RawJudgeSettings::default();
        assert!(drop_step_travel(d.drop_height, d.steps_per_second) < d.prediction_distance);
        let text = "drop_height = 0.05\nsteps_per_second = 120\n";
        let err = JudgeSettings::from_toml(text, Some(Path::new("judge.toml"))).unwrap_err();
        let msg = err.to_string();
        match err {
            SettingsError::DropTunnels {
                step_travel,
                steps_per_second,
                ..
            } => {
                assert!((step_travel - (2.0 * 9.81 * 0.05f64).sqrt() / 120.0).abs() < 1e-12);
                assert_eq!(steps_per_second, 120);
            }
            other => panic!("unexpected {other:?}"),
        }
        for part in [
            "judge.toml: ",
            "drop_height = 0.05",
            "steps_per_second = 120",
            "prediction_distance = 0.002",
        ] {
            assert!(msg.contains(part), "{part} not in {msg}");
        }
        // A larger prediction distance makes the same drop valid again.
        let ok = "drop_height = 0.05\nsteps_per_second = 120\nprediction_distance = 0.01\n";
        assert!(JudgeSettings::from_toml(ok, None).is_ok());
    }

    #[test]
    fn unknown_fields_and_nan_are_rejected() {
        assert!(matches!(
            JudgeSettings::from_toml("time_step = 0.01\n", None),
            Err(SettingsError::Parse { .. })
        ));
        let raw = RawJudgeSettings {
            drop_height: f64::NAN,
            ..Default::default()
        };
        assert!(matches!(raw.validate(None), Err(SettingsError::Invalid { .. })));
    }
}
