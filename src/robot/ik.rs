//! Closed-form inverse kinematics of the UR5 (our own derivation for the UR geometry with its
//! shoulder and wrist offsets), solution choice and branch keeping along paths.
//!
//! **Owns:** [`ur5_ik`] and its up-to-eight solutions ([`IkSolutions`]), the branch labels
//! ([`IkBranch`]), the choice among solutions and their ±2π equivalents inside the joint limits
//! (`RobotModel::ik`, `ik_nearest`, `ik_on_branch`, `ik_path`) and [`IkError`].
//! **Must not touch:** collision, limits other than [`JointLimits`], URDF files.
//!
//! **Main types:** [`IkSolutions`], [`IkBranch`], [`BranchSign`], [`IkError`], [`Unreachable`].
//!
//! # Derivation
//! Standard DH (see `kinematics`): frame `i` = frame `i − 1` · Rz(θᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ), with
//! α = (π/2, 0, 0, π/2, −π/2, 0), a = (0, a2, a3, 0, 0, 0), d = (d1, 0, 0, d4, d5, d6). Let
//! `T = flange_in_base` with rotation columns n, o, a and position p.
//!
//! 1. **θ1.** The flange is d6 along its z axis from the wrist-3 centre, so `p5 = p − d6·a` is the
//!    origin of frame 5. Axes 2, 3, 4 are all parallel to `z1 = (sin θ1, −cos θ1, 0)`, the origins
//!    of frames 1–3 lie in the plane through the base axis normal to z1, frame 4 sits d4 along z1
//!    from it and frame 5 d5 along z4 ⟂ z1. Hence `p5 · z1 = d4`: with `p5 = ρ(cos φ, sin φ)` in
//!    the base xy-plane, `ρ sin(θ1 − φ) = d4`, so θ1 = φ + asin(d4/ρ) (shoulder branch +, where
//!    the wrist centre lies ahead of the shoulder: `p5 · (cos θ1, sin θ1, 0) ≥ 0`) or
//!    φ + π − asin(d4/ρ) (branch −). ρ < d4 (beyond [`REACH_TOLERANCE`]) is unreachable;
//!    ρ = d4 is the shoulder singularity, where the two branches merge: when d4/ρ > 1 −
//!    [`MERGE_EPS`] one root θ1 = φ + π/2 is returned.
//! 2. **θ5.** z1 is y4 (since α4 = π/2), and z5 = z6 = a = −sin θ5·x4 + cos θ5·y4, so
//!    `a · z1 = cos θ5`. Expressing z1 in the flange frame gives
//!    `(n·z1, o·z1, a·z1) = (sin θ5 cos θ6, −sin θ5 sin θ6, cos θ5)`, so |sin θ5| =
//!    hypot(n·z1, o·z1) and θ5 = atan2(±|sin θ5|, a·z1) (wrist branch = the sign of sin θ5). Using
//!    atan2 instead of acos keeps θ5 accurate near 0 and π.
//! 3. **θ6** = atan2(−o·z1 / sin θ5, n·z1 / sin θ5). When
//!    |sin θ5| < [`WRIST_SINGULAR_EPS`] (wrist singularity: axes 4 and 6 align), θ6 is free; it is
//!    set to the caller's reference (0 for [`ur5_ik`], the current θ6 for `ik_nearest`) and θ4
//!    absorbs the rest, so the pose is still met (to about [`WRIST_SINGULAR_EPS`] · π rad).
//! 4. **θ2, θ3, θ4.** `T14 = T01⁻¹ · T · (T45 T56)⁻¹` is the planar 3R chain about z1: its origin
//!    is (x, y, d4) with x = a2 c2 + a3 c23, y = a2 s2 + a3 s23 and its rotation is
//!    Rz(θ2+θ3+θ4) Rx(π/2). Written out (no matrix products): z4 = R46ᵀ e_z in flange axes is
//!    (−s6, −c6, 0), so the frame-4 origin is p4 = p5 + d5 (s6·n + c6·o); x4 = R46ᵀ e_x is
//!    (c5 c6, −c5 s6, −s5); with x1 = (c1, s1, 0) and y1 = e_z, x = x1·p4, y = p4z − d1 and
//!    θ2 + θ3 + θ4 = atan2(x4z, x1·x4). Then cos θ3 = (x² + y² − a2² − a3²) / (2 a2 a3)
//!    (|cos θ3| > 1 + [`REACH_TOLERANCE`]: out of reach on this shoulder/wrist branch; within
//!    [`MERGE_EPS`] of ±1: the elbow singularity, arm stretched or folded, one root θ3 = 0 or
//!    π), θ3 = ±acos (elbow branch = the sign of sin θ3), θ2 = atan2(y, x) − atan2(a3 s3,
//!    a2 + a3 c3), and θ4 = θ2+θ3+θ4 − θ2 − θ3.
//!
//! Two θ1 × two θ5 × two θ3 give up to eight solutions, fewer at singularities (merged roots are
//! returned once) or where a branch is out of reach; each angle is wrapped to (−π, π].

use super::kinematics::{DhParameters, Ur5Kinematics};
use super::model::{JointLimits, RobotModel};
use super::{JOINTS, Joints};
use crate::geometry::Pose;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::fmt;

/// Below this |sin θ5| the wrist is treated as singular and θ6 is set to the reference value
/// (the pose error this introduces is below this figure times π, in radians).
pub const WRIST_SINGULAR_EPS: f64 = 1e-10;

/// Relative slack with which the arguments of asin (θ1) and acos (θ3) may exceed 1 before the
/// pose counts as out of reach; within it the roots are merged (position error ≲ 1e-10 m).
pub const REACH_TOLERANCE: f64 = 1e-10;

/// Where two roots merge: when d4/ρ (the sine giving θ1) or |cos θ3| exceeds 1 − this, the
/// two roots are one (θ1 − φ = π/2, θ3 = 0 or π), returned once with the `Plus` label; the pose
/// error this introduces is below 1e-12 m.
pub const MERGE_EPS: f64 = 1e-12;

/// The sign that picks one of two roots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BranchSign {
    /// The positive root (a zero value counts as positive).
    Plus,
    /// The negative root.
    Minus,
}

impl BranchSign {
    fn of(value: f64) -> BranchSign {
        if value >= 0.0 {
            BranchSign::Plus
        } else {
            BranchSign::Minus
        }
    }

    fn factor(self) -> f64 {
        match self {
            BranchSign::Plus => 1.0,
            BranchSign::Minus => -1.0,
        }
    }
}

impl fmt::Display for BranchSign {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            BranchSign::Plus => "+",
            BranchSign::Minus => "-",
        })
    }
}

/// Which of the eight IK solutions a configuration is, as three signs that can be read off any
/// joint vector ([`IkBranch::of`]):
/// - `shoulder`: the sign of `p5 · (cos θ1, sin θ1, 0)`, whether the wrist-3 centre lies ahead of
///   the base axis in the arm's plane (+) or behind it (−, the arm reaching over its back);
/// - `elbow`: the sign of sin θ3 (elbow up/down relative to the shoulder-wrist line);
/// - `wrist`: the sign of sin θ5 (wrist flipped or not).
///
/// Inside a branch the solution moves continuously with the pose; the labels change only at the
/// singularities where two branches meet (ρ = d4, θ3 ∈ {0, π}, θ5 ∈ {0, π}).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IkBranch {
    /// The θ1 root.
    pub shoulder: BranchSign,
    /// The θ3 root.
    pub elbow: BranchSign,
    /// The θ5 root.
    pub wrist: BranchSign,
}

impl IkBranch {
    /// The branch of joint vector `q` (radians) of the arm `kinematics`.
    pub fn of(kinematics: &Ur5Kinematics, q: &Joints) -> IkBranch {
        let frames = kinematics.frames_in_base(q);
        let p5 = frames[5].translation.vector;
        let (s1, c1) = q[0].sin_cos();
        IkBranch {
            shoulder: BranchSign::of(p5.x * c1 + p5.y * s1),
            elbow: BranchSign::of(q[2].sin()),
            wrist: BranchSign::of(q[4].sin()),
        }
    }
}

impl fmt::Display for IkBranch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "shoulder {}, elbow {}, wrist {}",
            self.shoulder, self.elbow, self.wrist
        )
    }
}

/// Up to eight IK solutions (radians, each joint in (−π, π]) with their branches; never empty
/// when returned by [`ur5_ik`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolutions {
    joints: [Joints; 8],
    branches: [IkBranch; 8],
    len: usize,
}

impl IkSolutions {
    fn empty() -> IkSolutions {
        let b = IkBranch {
            shoulder: BranchSign::Plus,
            elbow: BranchSign::Plus,
            wrist: BranchSign::Plus,
        };
        IkSolutions {
            joints: [[0.0; JOINTS]; 8],
            branches: [b; 8],
            len: 0,
        }
    }

    fn push(&mut self, q: Joints, branch: IkBranch) {
        if self.len < 8 {
            self.joints[self.len] = q;
            self.branches[self.len] = branch;
            self.len += 1;
        }
    }

    /// Number of distinct solutions (1..=8; fewer at singularities).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none (never true for a value returned by [`ur5_ik`]).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The solutions, radians, each joint in (−π, π].
    pub fn as_slice(&self) -> &[Joints] {
        &self.joints[..self.len]
    }

    /// The branch of each solution, in the order of [`IkSolutions::as_slice`].
    pub fn branches(&self) -> &[IkBranch] {
        &self.branches[..self.len]
    }

    /// The solution on `branch`, if the pose has one there.
    pub fn on_branch(&self, branch: IkBranch) -> Option<Joints> {
        self.branches()
            .iter()
            .position(|b| *b == branch)
            .map(|i| self.joints[i])
    }
}

/// Why a pose has no IK solution at all.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Unreachable {
    /// The wrist-3 centre is closer to the base axis than the shoulder offset allows.
    #[error("wrist centre is {distance:.4} m from the base axis, expected at least d4 = {minimum:.4} m")]
    WristNearBaseAxis {
        /// Its distance from the base z axis (m).
        distance: f64,
        /// d4 (m).
        minimum: f64,
    },
    /// The shoulder-to-wrist-1 distance is outside what the upper arm and forearm can span, on
    /// every shoulder and wrist branch.
    #[error(
        "shoulder-to-wrist distance is {distance:.4} m on the nearest branch, expected within [{minimum:.4}, {maximum:.4}] m"
    )]
    OutOfReach {
        /// The planar distance on the branch nearest to feasible (m).
        distance: f64,
        /// |a2| − |a3| in absolute value (m).
        minimum: f64,
        /// |a2| + |a3| (m).
        maximum: f64,
    },
}

/// Why inverse kinematics gave no usable configuration.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IkError {
    /// An input number is NaN or infinite.
    #[error("{field}[{index}] = {value}, expected a finite number")]
    NotFinite {
        /// Which input: `flange_in_base translation`, `flange_in_base rotation` (quaternion
        /// i, j, k, w), `current joints`, `wrist reference` or `weights`.
        field: &'static str,
        /// Index in it.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// The pose cannot be reached by any configuration.
    #[error("pose unreachable: {reason}")]
    Unreachable {
        /// What is out of reach.
        reason: Unreachable,
    },
    /// The DH parameters lack the UR structure this solver needs.
    #[error("dh parameter {parameter}[{index}] = {value}, expected {expected} for the UR closed-form solution")]
    NotUrGeometry {
        /// `a`, `d` or `alpha`.
        parameter: &'static str,
        /// 0-based index.
        index: usize,
        /// The value found.
        value: f64,
        /// What is required (e.g. `0`, `pi/2`, `a finite non-zero length`).
        expected: &'static str,
    },
    /// Every solution has a joint with no 2π-equivalent inside the joint limits.
    #[error("all {solutions} ik solutions lie outside the joint limits")]
    OutsideLimits {
        /// How many solutions the pose has.
        solutions: usize,
    },
    /// The requested branch has no solution inside the limits for this pose.
    #[error("no ik solution on branch ({branch}) inside the joint limits; {available} on other branches")]
    BranchUnavailable {
        /// The branch asked for.
        branch: IkBranch,
        /// Solutions available on other branches.
        available: usize,
    },
    /// A weight of the joint distance is negative or not finite.
    #[error("weights[{index}] = {value}, expected a finite value >= 0")]
    BadWeight {
        /// 0-based joint index.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A pose of a path failed.
    #[error("path pose {index}")]
    PathPoint {
        /// 0-based index of the pose in the path.
        index: usize,
        /// Why it failed.
        #[source]
        source: Box<IkError>,
    },
}

/// `x` wrapped to (−π, π].
pub fn wrap_to_pi(x: f64) -> f64 {
    // Fast paths for the angles the solver produces (sums of a few values in (−π, π]).
    if x > -PI && x <= PI {
        return x;
    }
    if x > PI && x <= 3.0 * PI {
        let y = x - TAU;
        if y > -PI {
            return y;
        }
    }
    if x > -3.0 * PI && x <= -PI {
        let y = x + TAU;
        if y <= PI {
            return y;
        }
    }
    let y = x.rem_euclid(TAU);
    if y > PI { y - TAU } else { y }
}

/// All IK solutions of `flange_in_base` (the flange/tool0 pose in the base frame) for the arm
/// `kinematics`, each joint in (−π, π]. At a wrist singularity θ6 = 0; see
/// [`ur5_ik_with_wrist_reference`].
pub fn ur5_ik(kinematics: &Ur5Kinematics, flange_in_base: &Pose) -> Result<IkSolutions, IkError> {
    ur5_ik_with_wrist_reference(kinematics, flange_in_base, 0.0)
}

/// As [`ur5_ik`], with θ6 = `wrist_reference` (rad, wrapped) where |sin θ5| <
/// [`WRIST_SINGULAR_EPS`] (θ4 then takes up the rest of the wrist rotation).
pub fn ur5_ik_with_wrist_reference(
    kinematics: &Ur5Kinematics,
    flange_in_base: &Pose,
    wrist_reference: f64,
) -> Result<IkSolutions, IkError> {
    check_pose(flange_in_base)?;
    if !wrist_reference.is_finite() {
        return Err(IkError::NotFinite {
            field: "wrist reference",
            index: 0,
            value: wrist_reference,
        });
    }
    let dh = &kinematics.dh;
    check_ur_structure(dh)?;
    let (d1, a2, a3, d4, d5, d6) = (dh.d[0], dh.a[1], dh.a[2], dh.d[3], dh.d[4], dh.d[5]);

    let r = flange_in_base.rotation.to_rotation_matrix();
    let r = r.matrix();
    let (n, o, a) = (r.column(0), r.column(1), r.column(2));
    let p = flange_in_base.translation.vector;

    // 1. θ1 from p5 · z1 = d4.
    let p5 = p - a * d6;
    let rho = p5.x.hypot(p5.y);
    if rho < d4 * (1.0 - REACH_TOLERANCE) {
        return Err(IkError::Unreachable {
            reason: Unreachable::WristNearBaseAxis {
                distance: rho,
                minimum: d4,
            },
        });
    }
    let phi = p5.y.atan2(p5.x);
    let sine = d4 / rho;
    let shoulder_roots = if sine >= 1.0 - MERGE_EPS {
        // Shoulder singularity: the wrist centre on the cylinder ρ = d4, one θ1.
        &[(BranchSign::Plus, phi + FRAC_PI_2)][..]
    } else {
        let alpha = sine.asin();
        &[(BranchSign::Plus, phi + alpha), (BranchSign::Minus, phi + PI - alpha)][..]
    };
    // Wrist and elbow roots, with the merged case first.
    const BOTH: [BranchSign; 2] = [BranchSign::Plus, BranchSign::Minus];

    let mut out = IkSolutions::empty();
    let mut nearest_c3_excess = f64::INFINITY;
    let mut nearest_distance = 0.0;
    for &(shoulder, t1) in shoulder_roots {
        let (s1, c1) = t1.sin_cos();
        // z1 = (s1, −c1, 0) expressed through the flange axes.
        let nz = n.x * s1 - n.y * c1;
        let oz = o.x * s1 - o.y * c1;
        let az = a.x * s1 - a.y * c1;
        let sin5_abs = (nz * nz + oz * oz).sqrt();
        // |z1| = 1 in exact arithmetic; normalising keeps (s5, c5) on the unit circle.
        let unit = (sin5_abs * sin5_abs + az * az).sqrt();
        // At a wrist singularity both θ5 roots are 0 (or π): one wrist branch.
        let wrist_singular = sin5_abs < WRIST_SINGULAR_EPS;
        let wrists = if wrist_singular { &BOTH[..1] } else { &BOTH[..] };
        for &wrist in wrists {
            // 2–3. θ5 and θ6 with their sines and cosines (the ratios atan2 is taken of).
            let sigma = wrist.factor();
            let (s5, c5) = (sigma * sin5_abs / unit, az / unit);
            let t5 = s5.atan2(c5);
            let (t6, s6, c6) = if wrist_singular {
                let (s6, c6) = wrist_reference.sin_cos();
                (wrist_reference, s6, c6)
            } else {
                let (s6, c6) = (-sigma * oz / sin5_abs, sigma * nz / sin5_abs);
                (s6.atan2(c6), s6, c6)
            };
            // 4. The planar chain of joints 2–4, i.e. T14 = T01⁻¹ T (T45 T56)⁻¹ written out: the
            // frame-4 origin is p4 = p5 − d5·z4 with z4 = −s6·n − c6·o, and x4 = c5 c6·n − c5 s6·o
            // − s5·a; in frame 1 (x1 = (c1, s1, 0), y1 = base z, origin d1 up) they give
            // x = x1·p4, y = p4z − d1 and θ2 + θ3 + θ4 = atan2(x4z, x1·x4).
            let p4 = p5 + (n * s6 + o * c6) * d5;
            let (x, y) = (c1 * p4.x + s1 * p4.y, p4.z - d1);
            let c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
            let excess = c3.abs() - 1.0;
            if excess > REACH_TOLERANCE {
                if excess < nearest_c3_excess {
                    nearest_c3_excess = excess;
                    nearest_distance = (x * x + y * y).sqrt();
                }
                continue;
            }
            let x4 = n * (c5 * c6) - o * (c5 * s6) - a * s5;
            let t234 = x4.z.atan2(c1 * x4.x + s1 * x4.y);
            let toward_wrist = y.atan2(x);
            // Elbow singularity (arm stretched or folded): one θ3.
            let (c3, s3_abs, elbows) = if c3.abs() >= 1.0 - MERGE_EPS {
                (c3.signum(), 0.0, &BOTH[..1])
            } else {
                // (1 − c)(1 + c) keeps sin θ3 accurate near the singularities.
                (c3, ((1.0 - c3) * (1.0 + c3)).sqrt(), &BOTH[..])
            };
            for &elbow in elbows {
                let s3 = elbow.factor() * s3_abs;
                let t3 = s3.atan2(c3);
                let t2 = toward_wrist - (a3 * s3).atan2(a2 + a3 * c3);
                let t4 = t234 - t2 - t3;
                let q = [t1, t2, t3, t4, t5, t6].map(wrap_to_pi);
                out.push(q, IkBranch { shoulder, elbow, wrist });
            }
        }
    }
    if out.is_empty() {
        return Err(IkError::Unreachable {
            reason: Unreachable::OutOfReach {
                distance: nearest_distance,
                minimum: (a2.abs() - a3.abs()).abs(),
                maximum: a2.abs() + a3.abs(),
            },
        });
    }
    Ok(out)
}

fn check_pose(flange_in_base: &Pose) -> Result<(), IkError> {
    let t = flange_in_base.translation.vector;
    if let Some(i) = t.iter().position(|v| !v.is_finite()) {
        return Err(IkError::NotFinite {
            field: "flange_in_base translation",
            index: i,
            value: t[i],
        });
    }
    let q = flange_in_base.rotation.coords;
    if let Some(i) = q.iter().position(|v| !v.is_finite()) {
        return Err(IkError::NotFinite {
            field: "flange_in_base rotation",
            index: i,
            value: q[i],
        });
    }
    Ok(())
}

fn check_ur_structure(dh: &DhParameters) -> Result<(), IkError> {
    const ALPHA: [(f64, &str); JOINTS] = [
        (FRAC_PI_2, "pi/2"),
        (0.0, "0"),
        (0.0, "0"),
        (FRAC_PI_2, "pi/2"),
        (-FRAC_PI_2, "-pi/2"),
        (0.0, "0"),
    ];
    let bad = |parameter, index, value: f64, expected| {
        Err(IkError::NotUrGeometry {
            parameter,
            index,
            value,
            expected,
        })
    };
    for (i, &(want, text)) in ALPHA.iter().enumerate() {
        let off = (dh.alpha[i] - want).abs();
        if off.is_nan() || off > 1e-12 {
            return bad("alpha", i, dh.alpha[i], text);
        }
    }
    for i in [0, 3, 4, 5] {
        if dh.a[i] != 0.0 {
            return bad("a", i, dh.a[i], "0");
        }
    }
    for i in [1, 2] {
        if dh.d[i] != 0.0 {
            return bad("d", i, dh.d[i], "0");
        }
        if !(dh.a[i].is_finite() && dh.a[i] != 0.0) {
            return bad("a", i, dh.a[i], "a finite non-zero length");
        }
    }
    if !(dh.d[3].is_finite() && dh.d[3] > 0.0) {
        return bad("d", 3, dh.d[3], "a finite positive offset");
    }
    for i in [0, 4, 5] {
        if !dh.d[i].is_finite() {
            return bad("d", i, dh.d[i], "a finite length");
        }
    }
    Ok(())
}

/// The 2π-equivalent of `value` inside `[lower, upper]` nearest to `target`, if any (rad).
pub fn nearest_equivalent(value: f64, target: f64, lower: f64, upper: f64) -> Option<f64> {
    // Within π of the target no other equivalent is nearer.
    if (value - target).abs() <= PI && value >= lower && value <= upper {
        return Some(value);
    }
    let k = ((target - value) / TAU).round();
    [k, k - 1.0, k + 1.0]
        .into_iter()
        .map(|k| value + k * TAU)
        .filter(|v| *v >= lower && *v <= upper)
        .min_by(|x, y| (x - target).abs().total_cmp(&(y - target).abs()))
        .or_else(|| {
            // Far from `target`: the equivalent closest to the range's nearest end.
            let t = target.clamp(lower, upper);
            let k = ((t - value) / TAU).round();
            [k, k - 1.0, k + 1.0]
                .into_iter()
                .map(|k| value + k * TAU)
                .filter(|v| *v >= lower && *v <= upper)
                .min_by(|x, y| (x - target).abs().total_cmp(&(y - target).abs()))
        })
}

/// Weighted joint distance `sqrt(Σ wᵢ (aᵢ − bᵢ)²)` (rad, or seconds with the default weights).
pub fn joint_distance(a: &Joints, b: &Joints, weights: &Joints) -> f64 {
    (0..JOINTS)
        .map(|i| weights[i] * (a[i] - b[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// `solution` moved joint by joint to its 2π-equivalent inside `limits` nearest to `target`.
fn within_limits(solution: &Joints, target: &Joints, limits: &JointLimits) -> Option<Joints> {
    let mut q = [0.0; JOINTS];
    for i in 0..JOINTS {
        q[i] = nearest_equivalent(solution[i], target[i], limits.lower[i], limits.upper[i])?;
    }
    Some(q)
}

fn check_joints(q: &Joints, field: &'static str) -> Result<(), IkError> {
    match q.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(IkError::NotFinite {
            field,
            index,
            value: q[index],
        }),
        None => Ok(()),
    }
}

impl RobotModel {
    /// The default weights of the joint distance used to pick the nearest solution:
    /// `1 / max_velocityᵢ²`, so [`joint_distance`] approximates seconds of motion at full speed
    /// (all UR5 joints share π rad/s, so this is the plain joint-space distance divided by π).
    pub fn ik_weights(&self) -> Joints {
        self.limits.max_velocity.map(|v| 1.0 / (v * v))
    }

    /// Every IK solution of `flange_in_base` (flange pose in the base frame) inside the joint
    /// limits: each solution once, each joint at its (−π, π] value when that is inside the limits,
    /// otherwise at its 2π-equivalent inside them nearest to it; solutions with a joint that has no
    /// equivalent inside the limits are dropped (θ6 = 0 at a wrist singularity).
    pub fn ik(&self, flange_in_base: &Pose) -> Result<Vec<Joints>, IkError> {
        let all = ur5_ik(&self.kinematics, flange_in_base)?;
        let inside: Vec<Joints> = all
            .as_slice()
            .iter()
            .filter_map(|s| within_limits(s, s, &self.limits))
            .collect();
        if inside.is_empty() {
            return Err(IkError::OutsideLimits { solutions: all.len() });
        }
        Ok(inside)
    }

    /// The configuration reaching `flange_in_base` nearest to `current` (rad): over all solutions
    /// and all their 2π-equivalents inside the limits, the one with the least
    /// [`joint_distance`] under [`RobotModel::ik_weights`]. At a wrist singularity θ6 =
    /// `current[5]`, so the wrist does not spin.
    pub fn ik_nearest(&self, flange_in_base: &Pose, current: &Joints) -> Result<Joints, IkError> {
        self.ik_nearest_weighted(flange_in_base, current, &self.ik_weights())
    }

    /// As [`RobotModel::ik_nearest`] with explicit weights (finite, ≥ 0).
    pub fn ik_nearest_weighted(
        &self,
        flange_in_base: &Pose,
        current: &Joints,
        weights: &Joints,
    ) -> Result<Joints, IkError> {
        check_joints(current, "current joints")?;
        if let Some(index) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(IkError::BadWeight {
                index,
                value: weights[index],
            });
        }
        let all = ur5_ik_with_wrist_reference(&self.kinematics, flange_in_base, current[5])?;
        // The distance is a sum over joints, so the per-joint nearest equivalent is optimal.
        all.as_slice()
            .iter()
            .filter_map(|s| within_limits(s, current, &self.limits))
            .map(|q| (joint_distance(&q, current, weights), q))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(_, q)| q)
            .ok_or(IkError::OutsideLimits { solutions: all.len() })
    }

    /// The solution of `flange_in_base` on `branch`, at the 2π-equivalents inside the limits
    /// nearest to `current` (rad); θ6 = `current[5]` at a wrist singularity.
    pub fn ik_on_branch(&self, flange_in_base: &Pose, branch: IkBranch, current: &Joints) -> Result<Joints, IkError> {
        check_joints(current, "current joints")?;
        let all = ur5_ik_with_wrist_reference(&self.kinematics, flange_in_base, current[5])?;
        all.on_branch(branch)
            .and_then(|s| within_limits(&s, current, &self.limits))
            .ok_or(IkError::BranchUnavailable {
                branch,
                available: all.branches().iter().filter(|b| **b != branch).count(),
            })
    }

    /// Joint vectors for a sequence of flange poses (in the base frame) that stay on the branch
    /// of `start` ([`IkBranch::of`]): pose `i` is solved on that branch, nearest to the solution
    /// of pose `i − 1` (to `start` for the first), so the arm never switches between elbow-up and
    /// elbow-down, wrist flips or shoulder sides along the path. A pose with no solution on the
    /// branch fails with [`IkError::PathPoint`] around [`IkError::BranchUnavailable`]; a path that
    /// must cross a singularity (where the labels change) therefore fails there rather than jump.
    pub fn ik_path(&self, flanges_in_base: &[Pose], start: &Joints) -> Result<Vec<Joints>, IkError> {
        check_joints(start, "current joints")?;
        let branch = IkBranch::of(&self.kinematics, start);
        let mut previous = *start;
        let mut out = Vec::with_capacity(flanges_in_base.len());
        for (index, pose) in flanges_in_base.iter().enumerate() {
            let q = self
                .ik_on_branch(pose, branch, &previous)
                .map_err(|e| IkError::PathPoint {
                    index,
                    source: Box::new(e),
                })?;
            out.push(q);
            previous = q;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests;
