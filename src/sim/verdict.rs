//! What a judgement found: the [`Verdict`] of one trial, the [`RobustVerdict`] over several, why a
//! judgement ended ([`Reason`]) and how far a body moved ([`Motion`]).
//!
//! **Owns:** the result types of `sim::judge` and their serialised form (poses as 16 row-major
//! numbers, durations in seconds), which `regrasp judge` prints and the dataset records.
//! **Must not touch:** the protocol that produces them (`sim::judge`).
//!
//! **Main types:** [`Verdict`], [`RobustVerdict`], [`Reason`], [`Motion`].

use crate::geometry::Pose;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// How far a body moved between release and the end of its judgement: the drift of its centre of
/// mass (m) and the angle of its rotation (rad).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// Centre-of-mass displacement, m.
    pub translation: f64,
    /// Rotation angle, rad.
    pub rotation: f64,
}

/// Why a judgement ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Reason {
    /// Both bodies stayed quiet for the whole rest window: stable.
    Settled,
    /// At the raised release pose the object overlaps the support or the table deeper than the
    /// tolerance (the pose intersects the support).
    Penetration {
        /// The deepest overlap, m.
        depth: f64,
        /// The limit it exceeds: `penetration_tolerance`, or the width of the thinner piece along
        /// the contact normal where that is smaller, m.
        tolerance: f64,
    },
    /// The object's centre of mass drifted beyond the limit.
    ObjectMoved {
        /// The drift, m.
        translation: f64,
        /// The limit, m.
        limit: f64,
    },
    /// The object rotated beyond the limit.
    ObjectRotated {
        /// The angle, rad.
        rotation: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// The support's centre of mass drifted beyond the limit.
    SupportMoved {
        /// The drift, m.
        translation: f64,
        /// The limit, m.
        limit: f64,
    },
    /// The support rotated beyond the limit.
    SupportRotated {
        /// The angle, rad.
        rotation: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// The simulated horizon ended before a full rest window: not stable.
    NotSettled,
    /// The horizon ended before a full rest window, but over its last `rocking_window` the bodies
    /// rocked in place within `rocking_max_translation` / `rocking_max_rotation_deg`: stable. This
    /// is the paper's "timeout counts as success" (§13.2), limited to motion that goes nowhere.
    Rocking,
}

impl Reason {
    /// Whether this ending makes the pose stable.
    pub fn is_stable(&self) -> bool {
        matches!(self, Reason::Settled | Reason::Rocking)
    }
}

/// The result of judging one pose in one trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// Whether the pose is stable (`reason` is [`Reason::Settled`] or [`Reason::Rocking`]).
    pub stable: bool,
    /// Why the judgement ended.
    pub reason: Reason,
    /// Object motion from the raised release pose to the end.
    pub object_motion: Motion,
    /// Support motion from its settled pose to the end (zero on the bare table).
    pub support_motion: Motion,
    /// The object's final pose in the support's final frame (in the table frame for the bare
    /// table); serialised as 16 numbers of a row-major 4×4 matrix.
    #[serde(with = "pose_as_row_major")]
    pub settled_object_in_support: Pose,
    /// Contact points at the end, m, empty after a failure. On a support: object–support contacts
    /// as points on the support's surface, in the support frame. On the bare table: object–table
    /// contacts as points on the *object's* surface, in the table frame (z = 0 is the table top;
    /// a point lies within `contact_report_distance` of it).
    pub contacts_in_support: Vec<Point3<f64>>,
    /// Simulated time from release to the end, serialised in seconds.
    #[serde(with = "duration_as_seconds")]
    pub sim_time: Duration,
}

/// The result of [`crate::sim::judge::StabilityJudge::judge_robust`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustVerdict {
    /// Stable in every trial.
    pub stable: bool,
    /// The trials asked for.
    pub trials: usize,
    /// The verdict of each trial run, in order; trial 0 is the unperturbed one. Trials stop at the
    /// first failure, so an unstable pose has fewer verdicts than `trials`. Never empty when
    /// made by [`crate::sim::judge::StabilityJudge::judge_robust`], but a deserialised or hand-built value may be.
    pub verdicts: Vec<Verdict>,
}

impl RobustVerdict {
    /// The unperturbed verdict (trial 0), whose settled pose and contacts are the pose's labels;
    /// `None` when `verdicts` is empty.
    pub fn nominal(&self) -> Option<&Verdict> {
        self.verdicts.first()
    }

    /// The verdict shown for the pose: the first failing trial's, else the unperturbed one, with
    /// its trial index; `None` when `verdicts` is empty.
    pub fn deciding(&self) -> Option<(usize, &Verdict)> {
        self.verdicts
            .iter()
            .enumerate()
            .find(|(_, v)| !v.stable)
            .or_else(|| self.nominal().map(|v| (0, v)))
    }
}

/// Serde of a [`Pose`] as 16 numbers of a row-major 4×4 matrix (validated on reading).
mod pose_as_row_major {
    use crate::geometry::{Pose, pose_from_row_major, pose_to_row_major};
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(pose: &Pose, s: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(&pose_to_row_major(pose), s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Pose, D::Error> {
        let m = <[f64; 16]>::deserialize(d)?;
        pose_from_row_major(&m).map_err(serde::de::Error::custom)
    }
}

/// Serde of a [`std::time::Duration`] as seconds (f64).
mod duration_as_seconds {
    use serde::{Deserialize, Deserializer, Serializer};
    use std::time::Duration;

    pub fn serialize<S: Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(d.as_secs_f64())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Duration, D::Error> {
        let secs = f64::deserialize(d)?;
        Duration::try_from_secs_f64(secs).map_err(serde::de::Error::custom)
    }
}
