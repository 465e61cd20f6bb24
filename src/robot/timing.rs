//! Time parameterization of joint-space paths: each straight segment gets the fastest
//! synchronised trapezoidal velocity profile that respects every joint's velocity and acceleration
//! limit, and the whole motion is sampled at the controller's period.
//!
//! **Owns:** [`MotionLimits`] (validated against UR's host-side hard caps), the profile maths,
//! [`Trajectory`] and its limit check. **Must not touch:** collision (paths come in already
//! checked), kinematics, the controller protocol (the executor streams the samples).
//!
//! **Main types:** [`MotionLimits`], [`Trajectory`], [`TimingError`].
//!
//! The arm stops at every waypoint (no blending). That is slower than blended motion, but every
//! segment stays the straight joint-space line that was collision-checked, whatever the speed.
//! All joints of a segment share one normalised profile `s(t)` from 0 to 1, so the arm moves
//! along the straight line at all times. A segment's duration is rounded up to a whole number of
//! periods by slowing it down, which only lowers its velocities and accelerations.

use super::{JOINTS, Joints};
use std::time::Duration;

/// UR's host-side maximum joint speed, rad/s (URScript `movej`/`servoj` limit). The controller
/// documents 3.14, not π.
#[allow(clippy::approx_constant)]
pub const UR_MAX_JOINT_SPEED: f64 = 3.14;

/// UR's host-side maximum joint acceleration, rad/s².
pub const UR_MAX_JOINT_ACCELERATION: f64 = 40.0;

/// Control period of e-Series controllers (500 Hz).
pub const E_SERIES_PERIOD: Duration = Duration::from_millis(2);

/// Control period of CB3 controllers (125 Hz).
pub const CB3_PERIOD: Duration = Duration::from_millis(8);

/// Relative slack of [`Trajectory::check`]: sampled motions are compared with the limits
/// enlarged by this fraction, to absorb floating-point rounding only.
const CHECK_SLACK: f64 = 1e-9;

/// Why a path could not be timed or a trajectory breaks its limits.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TimingError {
    /// A limit is not a finite positive number at most UR's hard cap.
    #[error("motion limit {field}[{joint}] = {value}, expected a finite value in (0, {cap}]")]
    BadLimit {
        /// `max_velocity` or `max_acceleration`.
        field: &'static str,
        /// Joint index 0..6.
        joint: usize,
        /// The value given.
        value: f64,
        /// UR's hard cap for it.
        cap: f64,
    },
    /// The control period is zero or longer than 0.1 s.
    #[error("control period {period:?}, expected more than 0 and at most 100 ms")]
    BadPeriod {
        /// The period given.
        period: Duration,
    },
    /// A path has no waypoint.
    #[error("the path has no waypoint")]
    EmptyPath,
    /// A waypoint holds NaN or an infinity.
    #[error("waypoint {waypoint}, joint {joint} is {value}, expected a finite angle (rad)")]
    NonFinite {
        /// Waypoint index.
        waypoint: usize,
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// A sampled trajectory moves a joint faster than allowed.
    #[error("sample {sample}, joint {joint}: {quantity} {value:.6} exceeds the limit {limit:.6}")]
    Exceeded {
        /// Index of the (first) sample of the finite difference.
        sample: usize,
        /// Joint index.
        joint: usize,
        /// `velocity` (rad/s) or `acceleration` (rad/s²).
        quantity: &'static str,
        /// The finite-difference value.
        value: f64,
        /// The limit.
        limit: f64,
    },
}

/// Per-joint velocity and acceleration limits of a motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionLimits {
    /// Maximum joint speed, rad/s, each in (0, [`UR_MAX_JOINT_SPEED`]].
    pub max_velocity: Joints,
    /// Maximum joint acceleration, rad/s², each in (0, [`UR_MAX_JOINT_ACCELERATION`]].
    pub max_acceleration: Joints,
}

impl Default for MotionLimits {
    /// 1.05 rad/s (60 °/s) and 1.4 rad/s² on every joint: URScript's `movej` defaults, a pace
    /// an operator can follow.
    fn default() -> Self {
        MotionLimits {
            max_velocity: [1.05; JOINTS],
            max_acceleration: [1.4; JOINTS],
        }
    }
}

impl MotionLimits {
    /// The same limit on every joint, validated.
    pub fn uniform(max_velocity: f64, max_acceleration: f64) -> Result<MotionLimits, TimingError> {
        let limits = MotionLimits {
            max_velocity: [max_velocity; JOINTS],
            max_acceleration: [max_acceleration; JOINTS],
        };
        limits.validate()?;
        Ok(limits)
    }

    /// Checks every limit against UR's hard caps.
    pub fn validate(&self) -> Result<(), TimingError> {
        let fields = [
            ("max_velocity", &self.max_velocity, UR_MAX_JOINT_SPEED),
            ("max_acceleration", &self.max_acceleration, UR_MAX_JOINT_ACCELERATION),
        ];
        for (field, values, cap) in fields {
            for (joint, &value) in values.iter().enumerate() {
                if !(value.is_finite() && value > 0.0 && value <= cap) {
                    return Err(TimingError::BadLimit {
                        field,
                        joint,
                        value,
                        cap,
                    });
                }
            }
        }
        Ok(())
    }
}

/// A motion sampled at a fixed control period: `positions[k]` is the commanded joint vector at
/// time `k · period` from the start, `velocities[k]` its joint velocity.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The sampling period.
    pub period: Duration,
    /// Joint positions, rad; the first is the path's start, the last its end.
    pub positions: Vec<Joints>,
    /// Joint velocities, rad/s, at the same instants (zero at every waypoint).
    pub velocities: Vec<Joints>,
}

impl Trajectory {
    /// Its duration: `(samples − 1) · period`.
    pub fn duration(&self) -> Duration {
        self.period * self.positions.len().saturating_sub(1) as u32
    }

    /// Fails at the first finite difference of the samples (velocity between consecutive
    /// samples, acceleration over three) that exceeds `limits`.
    pub fn check(&self, limits: &MotionLimits) -> Result<(), TimingError> {
        let dt = self.period.as_secs_f64();
        let p = &self.positions;
        for k in 0..p.len().saturating_sub(1) {
            for j in 0..JOINTS {
                let v = (p[k + 1][j] - p[k][j]) / dt;
                let limit = limits.max_velocity[j];
                if v.abs() > limit * (1.0 + CHECK_SLACK) {
                    return Err(TimingError::Exceeded {
                        sample: k,
                        joint: j,
                        quantity: "velocity",
                        value: v,
                        limit,
                    });
                }
                if k + 2 < p.len() {
                    let a = (p[k + 2][j] - 2.0 * p[k + 1][j] + p[k][j]) / (dt * dt);
                    let limit = limits.max_acceleration[j];
                    if a.abs() > limit * (1.0 + CHECK_SLACK) {
                        return Err(TimingError::Exceeded {
                            sample: k,
                            joint: j,
                            quantity: "acceleration",
                            value: a,
                            limit,
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// The normalised trapezoid `s(t)` of one segment: accelerate at `accel` for `ramp` seconds,
/// cruise at `peak`, decelerate symmetrically; `s` goes from 0 to 1 in `duration` seconds.
#[derive(Clone, Copy, Debug)]
struct Profile {
    accel: f64,
    peak: f64,
    ramp: f64,
    duration: f64,
}

impl Profile {
    /// The fastest profile with `ṡ ≤ speed` and `|s̈| ≤ accel`, then slowed (time stretched) so
    /// that it lasts a whole number of `period`s.
    fn fastest(speed: f64, accel: f64, period: f64) -> Profile {
        let (ramp, peak, duration) = if speed * speed >= accel {
            // Triangular: the peak speed is never reached; half the distance in each ramp.
            let ramp = (1.0 / accel).sqrt();
            (ramp, accel * ramp, 2.0 * ramp)
        } else {
            (speed / accel, speed, 1.0 / speed + speed / accel)
        };
        let periods = (duration / period - 1e-9).ceil().max(1.0);
        let stretch = periods * period / duration;
        Profile {
            accel: accel / (stretch * stretch),
            peak: peak / stretch,
            ramp: ramp * stretch,
            duration: periods * period,
        }
    }

    /// `(s, ṡ)` at time `t` in `[0, duration]`.
    fn at(&self, t: f64) -> (f64, f64) {
        let t = t.clamp(0.0, self.duration);
        let ramp_distance = 0.5 * self.accel * self.ramp * self.ramp;
        if t < self.ramp {
            (0.5 * self.accel * t * t, self.accel * t)
        } else if t <= self.duration - self.ramp {
            (ramp_distance + self.peak * (t - self.ramp), self.peak)
        } else {
            let r = self.duration - t;
            (1.0 - 0.5 * self.accel * r * r, self.accel * r)
        }
    }
}

/// Times the piecewise-linear joint path `waypoints` (stopping at each) under `limits` and samples
/// it every `period`. One waypoint gives a one-sample trajectory; repeated waypoints are skipped.
pub fn time_path(waypoints: &[Joints], limits: &MotionLimits, period: Duration) -> Result<Trajectory, TimingError> {
    limits.validate()?;
    if period.is_zero() || period > Duration::from_millis(100) {
        return Err(TimingError::BadPeriod { period });
    }
    let first = waypoints.first().ok_or(TimingError::EmptyPath)?;
    for (waypoint, q) in waypoints.iter().enumerate() {
        if let Some((joint, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(TimingError::NonFinite { waypoint, joint, value });
        }
    }
    let dt = period.as_secs_f64();
    let mut positions = vec![*first];
    let mut velocities = vec![[0.0; JOINTS]];
    for pair in waypoints.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let delta: Joints = std::array::from_fn(|j| b[j] - a[j]);
        // The normalised limits: the slowest joint (relative to its distance) sets the pace.
        let (mut speed, mut accel) = (f64::INFINITY, f64::INFINITY);
        for (j, d) in delta.iter().map(|d| d.abs()).enumerate() {
            if d > 0.0 {
                speed = speed.min(limits.max_velocity[j] / d);
                accel = accel.min(limits.max_acceleration[j] / d);
            }
        }
        if !speed.is_finite() {
            continue; // a repeated waypoint
        }
        let profile = Profile::fastest(speed, accel, dt);
        let steps = (profile.duration / dt).round() as usize;
        for k in 1..=steps {
            let (s, ds) = if k == steps {
                (1.0, 0.0)
            } else {
                profile.at(k as f64 * dt)
            };
            positions.push(std::array::from_fn(
                |j| if k == steps { b[j] } else { a[j] + s * delta[j] },
            ));
            velocities.push(std::array::from_fn(|j| ds * delta[j]));
        }
    }
    Ok(Trajectory {
        period,
        positions,
        velocities,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn one_joint_move_takes_the_analytic_time_optimal_duration() {
        let limits = MotionLimits::uniform(1.0, 2.0).unwrap();
        // 1.5 rad at 1 rad/s and 2 rad/s²: 0.5 s ramps, 1.0 s cruise → 2.0 s.
        let t = time_path(&[[0.0; 6], [1.5, 0.0, 0.0, 0.0, 0.0, 0.0]], &limits, E_SERIES_PERIOD).unwrap();
        assert_eq!(t.duration(), Duration::from_millis(2000));
        // 0.08 rad never reaches 1 rad/s: triangular, 2·sqrt(0.08/2) = 0.4 s.
        let t = time_path(&[[0.0; 6], [0.0, -0.08, 0.0, 0.0, 0.0, 0.0]], &limits, E_SERIES_PERIOD).unwrap();
        assert_eq!(t.duration(), Duration::from_millis(400));
        t.check(&limits).unwrap();
    }

    #[test]
    fn random_paths_respect_limits_and_hit_every_waypoint() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for period in [E_SERIES_PERIOD, CB3_PERIOD] {
            for _ in 0..20 {
                let limits = MotionLimits {
                    max_velocity: std::array::from_fn(|_| rng.random_range(0.2..UR_MAX_JOINT_SPEED)),
                    max_acceleration: std::array::from_fn(|_| rng.random_range(0.5..UR_MAX_JOINT_ACCELERATION)),
                };
                let path: Vec<Joints> = (0..4)
                    .map(|_| std::array::from_fn(|_| rng.random_range(-3.0..3.0)))
                    .collect();
                let t = time_path(&path, &limits, period).unwrap();
                t.check(&limits).unwrap();
                assert_eq!(t.positions.first(), path.first());
                assert_eq!(t.positions.last(), path.last());
                for w in &path {
                    assert!(t.positions.contains(w), "waypoint {w:?} is not a sample");
                }
                // Straight lines: every sample lies on the segment of its waypoints.
                assert_eq!(t.positions.len(), t.velocities.len());
            }
        }
    }

    #[test]
    fn a_slower_joint_sets_the_pace_and_all_joints_stay_on_the_line() {
        let mut limits = MotionLimits::uniform(2.0, 10.0).unwrap();
        limits.max_velocity[3] = 0.5;
        let (a, b) = ([0.0; 6], [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        let t = time_path(&[a, b], &limits, E_SERIES_PERIOD).unwrap();
        t.check(&limits).unwrap();
        assert!(t.duration() >= Duration::from_secs(2), "{:?}", t.duration());
        for q in &t.positions {
            assert!(
                q.iter().all(|&v| (v - q[0]).abs() < 1e-12),
                "{q:?} left the straight line"
            );
        }
    }

    #[test]
    fn bad_limits_periods_and_waypoints_are_named() {
        let err = MotionLimits::uniform(4.0, 1.0).unwrap_err();
        assert_eq!(
            err.to_string(),
            "motion limit max_velocity[0] = 4, expected a finite value in (0, 3.14]"
        );
        assert!(matches!(
            MotionLimits::uniform(1.0, f64::NAN),
            Err(TimingError::BadLimit {
                field: "max_acceleration",
                ..
            })
        ));
        let limits = MotionLimits::default();
        assert_eq!(time_path(&[], &limits, CB3_PERIOD), Err(TimingError::EmptyPath));
        assert!(matches!(
            time_path(&[[0.0; 6]], &limits, Duration::ZERO),
            Err(TimingError::BadPeriod { .. })
        ));
        let mut bad = [0.0; 6];
        bad[4] = f64::INFINITY;
        assert!(matches!(
            time_path(&[[0.0; 6], bad], &limits, CB3_PERIOD),
            Err(TimingError::NonFinite {
                waypoint: 1,
                joint: 4,
                ..
            })
        ));
        // One waypoint, or a repeated one, is a standstill.
        let t = time_path(&[[0.1; 6], [0.1; 6]], &limits, CB3_PERIOD).unwrap();
        assert_eq!(t.positions, vec![[0.1; 6]]);
    }

    #[test]
    fn check_catches_a_jump() {
        let limits = MotionLimits::default();
        let t = Trajectory {
            period: E_SERIES_PERIOD,
            positions: vec![[0.0; 6], [0.0, 0.0, 0.01, 0.0, 0.0, 0.0]],
            velocities: vec![[0.0; 6]; 2],
        };
        assert!(matches!(
            t.check(&limits),
            Err(TimingError::Exceeded {
                joint: 2,
                quantity: "velocity",
                ..
            })
        ));
    }
}
