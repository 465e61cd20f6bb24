//! The physics stability judge: is an object, released 1 cm above a pose on a support (or on the
//! bare table), still there once everything comes to rest?
//!
//! **Owns:** the judging protocol (support settling, the raised release, the initial-penetration
//! test, the drift limits, the rest window, the simulated horizon, the robust trials with
//! randomized friction, mass and a push) that produces the results of `sim::verdict`; the
//! per-judge cache of built bodies and settled supports. **Must not touch:** rapier types (they
//! stay in `sim::physics`), files, the camera, wall-clock time (everything is simulated time, so
//! a verdict is a pure function of its inputs).
//!
//! **Main types:** [`StabilityJudge`], [`Trial`], [`Verdict`], [`Reason`], [`Motion`],
//! [`RobustVerdict`], [`JudgeError`]. The protocol and its deviations from the paper are in
//! `docs/physics.md`.

use crate::geometry::Pose;
use crate::seed;
use crate::shapes::Shape;
use crate::sim::physics::{BodyHandle, BodyModel, Material, PhysicsError, TableWorld};
use crate::sim::settings::JudgeSettings;
pub use crate::sim::verdict::{Motion, Reason, RobustVerdict, Verdict};
use nalgebra::{Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Errors of the judge.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JudgeError {
    /// The object or support cannot be turned into a rigid body.
    #[error("cannot simulate the {role}")]
    Shape {
        /// `object` or `support`.
        role: &'static str,
        /// The cause.
        #[source]
        source: PhysicsError,
    },
    /// The pose has a non-finite component.
    #[error("object_in_support has a non-finite component, expected finite numbers")]
    NonFinitePose,
}

/// A velocity change given to the object once it first comes to rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Push {
    /// Added centre-of-mass velocity, m/s (world axes).
    pub linear: Vector3<f64>,
    /// Added angular velocity, rad/s (world axes).
    pub angular: Vector3<f64>,
}

/// The perturbation of one trial: factors on each body's friction coefficient and mass, and an
/// optional push. [`Trial::nominal`] is the unperturbed trial.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// Factor on the object's friction coefficient.
    pub object_friction_scale: f64,
    /// Factor on the support's friction coefficient.
    pub support_friction_scale: f64,
    /// Factor on the table's friction coefficient.
    pub ground_friction_scale: f64,
    /// Factor on the object's mass.
    pub object_mass_scale: f64,
    /// Factor on the support's mass.
    pub support_mass_scale: f64,
    /// The push, if any, given once the object first completes a rest window; a second full
    /// rest window is then required.
    pub push: Option<Push>,
}

impl Trial {
    /// No perturbation.
    pub fn nominal() -> Trial {
        Trial {
            object_friction_scale: 1.0,
            support_friction_scale: 1.0,
            ground_friction_scale: 1.0,
            object_mass_scale: 1.0,
            support_mass_scale: 1.0,
            push: None,
        }
    }

    /// A random trial in the ranges of `settings` (`trial_*`): each factor uniform in its range,
    /// the push horizontal in a uniform direction with speed `trial_push_speed`, and an angular
    /// push of `trial_push_angular_speed` about a uniform axis.
    pub fn random(settings: &JudgeSettings, rng: &mut seed::Rng) -> Trial {
        let r = settings.raw();
        let mut uniform = |[lo, hi]: [f64; 2]| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let object_friction_scale = uniform(r.trial_friction_scale);
        let support_friction_scale = uniform(r.trial_friction_scale);
        let ground_friction_scale = uniform(r.trial_friction_scale);
        let object_mass_scale = uniform(r.trial_mass_scale);
        let support_mass_scale = uniform(r.trial_mass_scale);
        let heading = rng.random_range(0.0..std::f64::consts::TAU);
        let axis = crate::geometry::uniform_rotation(rng) * Vector3::z();
        Trial {
            object_friction_scale,
            support_friction_scale,
            ground_friction_scale,
            object_mass_scale,
            support_mass_scale,
            push: Some(Push {
                linear: Vector3::new(heading.cos(), heading.sin(), 0.0) * r.trial_push_speed,
                angular: axis * r.trial_push_angular_speed,
            }),
        }
    }
}

/// A support after settling alone on the table.
#[derive(Clone, Copy, Debug)]
struct SettledSupport {
    support_in_world: Pose,
}

/// Built bodies and settled supports, keyed by a fingerprint of the shape.
#[derive(Default)]
struct Cache {
    models: HashMap<u64, Arc<BodyModel>>,
    settled: HashMap<u64, SettledSupport>,
}

/// Entries kept before the cache is emptied (bounds memory when judging many shapes).
const CACHE_LIMIT: usize = 256;

/// FNV-1a over the bits of everything that determines a shape's physics.
fn fingerprint(shape: &Shape) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h = (h ^ *b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(shape.name.as_bytes());
    eat(&shape.density.to_bits().to_le_bytes());
    for part in &shape.parts {
        eat(&part.density.to_bits().to_le_bytes());
        eat(&(part.vertices.len() as u64).to_le_bytes());
        for p in &part.vertices {
            for c in p.coords.iter() {
                eat(&c.to_bits().to_le_bytes());
            }
        }
    }
    h
}

/// The physics stability judge. Cheap to share between threads (`&self` methods; the cache is
/// behind a mutex that is held only for look-ups). Verdicts depend only on the settings and the
/// inputs, never on the cache state or the order of calls.
pub struct StabilityJudge {
    settings: JudgeSettings,
    cache: Mutex<Cache>,
}

/// Angle of the rotation taking `a` to `b`, rad.
fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// Where a body is at one step: its centre of mass (world, m) and orientation.
type BodyState = (Point3<f64>, UnitQuaternion<f64>);

/// Decides rest over a sliding window. The bodies are at rest once, for `needed` consecutive
/// steps, every body stayed within `max_translation` (centre of mass, m) and `max_rotation` (rad)
/// of where it was at the window's first step: its mean speed over the window was below the rest
/// speeds. A window-mean test rather than the paper's instantaneous velocities, because thin,
/// light pieces resting on hull contacts show solver jitter of a few 0.1 rad/s without going
/// anywhere, and a single quiet sample can also be the top of a bounce.
struct RestWindow {
    anchor: Vec<BodyState>,
    steps: u32,
    needed: u32,
    max_translation: f64,
    max_rotation: f64,
}

impl RestWindow {
    /// The rest window of `settings`: `rest_window` long, its limits the rest speeds times its
    /// length.
    fn new(settings: &JudgeSettings) -> RestWindow {
        let r = settings.raw();
        let needed = settings.rest_steps();
        let span = needed as f64 * settings.dt().as_secs_f64();
        RestWindow::with_limits(needed, r.rest_linear_speed * span, r.rest_angular_speed * span)
    }

    /// The rocking window of `settings` (see [`Reason::Rocking`]).
    fn rocking(settings: &JudgeSettings) -> RestWindow {
        let r = settings.raw();
        RestWindow::with_limits(
            settings.steps_for(r.rocking_window),
            r.rocking_max_translation,
            r.rocking_max_rotation_deg.to_radians(),
        )
    }

    fn with_limits(needed: u32, max_translation: f64, max_rotation: f64) -> RestWindow {
        RestWindow {
            anchor: Vec::new(),
            steps: 0,
            needed,
            max_translation,
            max_rotation,
        }
    }

    /// Records the bodies' states after one step; true once a full window has passed at rest.
    fn observe(&mut self, bodies: &[BodyState]) -> bool {
        let within = self.anchor.len() == bodies.len()
            && self.anchor.iter().zip(bodies).all(|(a, b)| {
                (b.0 - a.0).norm() <= self.max_translation && angle_between(&a.1, &b.1) <= self.max_rotation
            });
        if within {
            self.steps += 1;
            self.steps >= self.needed
        } else {
            self.restart_at(bodies);
            false
        }
    }

    /// Starts a new window at these states (after a push, or when a body left the window).
    fn restart_at(&mut self, bodies: &[BodyState]) {
        self.anchor.clear();
        self.anchor.extend_from_slice(bodies);
        self.steps = 0;
    }
}

/// Which body a drift limit applies to.
#[derive(Clone, Copy)]
enum Role {
    Object,
    Support,
}

/// A body's motion since its start (centre of mass, rotation) in `world`.
/// The centre of mass and orientation of body `h` now.
fn body_state(world: &TableWorld, h: BodyHandle) -> BodyState {
    (world.center_of_mass(h), world.pose(h).rotation)
}

fn motion_since(world: &TableWorld, h: BodyHandle, start: &(Point3<f64>, UnitQuaternion<f64>)) -> Motion {
    Motion {
        translation: (world.center_of_mass(h) - start.0).norm(),
        rotation: angle_between(&start.1, &world.pose(h).rotation),
    }
}

/// The failure when `motion` exceeds `limit` (translation checked first), else `None`.
fn drift_failure(role: Role, motion: &Motion, limit: &Motion) -> Option<Reason> {
    if motion.translation > limit.translation {
        let (translation, limit) = (motion.translation, limit.translation);
        return Some(match role {
            Role::Object => Reason::ObjectMoved { translation, limit },
            Role::Support => Reason::SupportMoved { translation, limit },
        });
    }
    if motion.rotation > limit.rotation {
        let (rotation, limit) = (motion.rotation, limit.rotation);
        return Some(match role {
            Role::Object => Reason::ObjectRotated { rotation, limit },
            Role::Support => Reason::SupportRotated { rotation, limit },
        });
    }
    None
}

impl StabilityJudge {
    /// A judge with these settings.
    pub fn new(settings: JudgeSettings) -> StabilityJudge {
        StabilityJudge {
            settings,
            cache: Mutex::new(Cache::default()),
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &JudgeSettings {
        &self.settings
    }

    fn model(&self, shape: &Shape, role: &'static str) -> Result<(u64, Arc<BodyModel>), JudgeError> {
        let key = fingerprint(shape);
        if let Some(m) = self.lock().models.get(&key) {
            return Ok((key, m.clone()));
        }
        let model = Arc::new(BodyModel::new(shape).map_err(|source| JudgeError::Shape { role, source })?);
        let mut cache = self.lock();
        if cache.models.len() >= CACHE_LIMIT {
            cache.models.clear();
        }
        cache.models.insert(key, model.clone());
        Ok((key, model))
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Cache> {
        // A panic while holding the lock cannot leave the cache inconsistent (inserts are atomic).
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn nominal_material(&self, friction: f64) -> Material {
        Material {
            friction,
            mass_scale: 1.0,
        }
    }

    /// Lets the support settle alone on the table from its canonical pose (lowest point on
    /// z = 0), for at most `support_settle_horizon` or until a rest window passes.
    fn settle_support(&self, key: u64, model: &BodyModel) -> SettledSupport {
        if let Some(s) = self.lock().settled.get(&key) {
            return *s;
        }
        let r = self.settings.raw();
        let start = Pose::translation(0.0, 0.0, model.table_penetration(&Pose::identity()));
        let mut world = TableWorld::new(&self.settings, 1.0);
        let h = world.add_dynamic(model, &start, self.nominal_material(r.friction_support));
        let mut rest = RestWindow::new(&self.settings);
        for _ in 0..self.settings.support_settle_steps() {
            world.step();
            if rest.observe(&[body_state(&world, h)]) {
                break;
            }
        }
        let settled = SettledSupport {
            support_in_world: world.pose(h),
        };
        let mut cache = self.lock();
        if cache.settled.len() >= CACHE_LIMIT {
            cache.settled.clear();
        }
        cache.settled.insert(key, settled);
        settled
    }

    /// Judges one pose in one trial. `support = None` is the bare table, whose frame has its top
    /// surface at z = 0. `object_in_support` is the object's pose in the support's frame (the
    /// shape frame of its canonical resting pose); the object is released `drop_height` above it.
    pub fn judge(
        &self,
        support: Option<&Shape>,
        object: &Shape,
        object_in_support: &Pose,
        trial: &Trial,
    ) -> Result<Verdict, JudgeError> {
        let finite = object_in_support.translation.vector.iter().all(|v| v.is_finite())
            && object_in_support.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(JudgeError::NonFinitePose);
        }
        let r = self.settings.raw();
        let (_, object_model) = self.model(object, "object")?;
        let support_model = match support {
            Some(s) => {
                let (key, m) = self.model(s, "support")?;
                let settled = self.settle_support(key, &m);
                Some((m, settled.support_in_world))
            }
            None => None,
        };
        let support_in_world = support_model.as_ref().map_or_else(Pose::identity, |(_, p)| *p);
        let placed_in_world = support_in_world * object_in_support;
        let released_in_world = Translation3::new(0.0, 0.0, r.drop_height) * placed_in_world;

        // Initial penetration, at the raised pose.
        let overlap = object_model.worst_overlap(
            &released_in_world,
            support_model.as_ref().map(|(m, pose)| (m.as_ref(), pose)),
            r.penetration_tolerance,
        );
        if let Some(overlap) = overlap.filter(|o| o.exceeds()) {
            return Ok(Verdict {
                stable: false,
                reason: Reason::Penetration {
                    depth: overlap.depth,
                    tolerance: overlap.limit,
                },
                object_motion: Motion::default(),
                support_motion: Motion::default(),
                settled_object_in_support: *object_in_support,
                contacts_in_support: Vec::new(),
                sim_time: Duration::ZERO,
            });
        }

        let mut world = TableWorld::new(&self.settings, trial.ground_friction_scale);
        let support_h = support_model.as_ref().map(|(m, pose)| {
            world.add_dynamic(
                m,
                pose,
                Material {
                    friction: r.friction_support * trial.support_friction_scale,
                    mass_scale: trial.support_mass_scale,
                },
            )
        });
        let object_h = world.add_dynamic(
            &object_model,
            &released_in_world,
            Material {
                friction: r.friction_object * trial.object_friction_scale,
                mass_scale: trial.object_mass_scale,
            },
        );
        self.run(world, object_h, support_h, trial)
    }

    fn run(
        &self,
        mut world: TableWorld,
        object_h: BodyHandle,
        support_h: Option<BodyHandle>,
        trial: &Trial,
    ) -> Result<Verdict, JudgeError> {
        let s = &self.settings;
        let r = s.raw();
        let object_limit = Motion {
            translation: r.object_max_translation,
            rotation: s.object_max_rotation(),
        };
        let support_limit = Motion {
            translation: r.support_max_translation,
            rotation: s.support_max_rotation(),
        };
        let start = |h: BodyHandle| (world.center_of_mass(h), world.pose(h).rotation);
        let object0 = start(object_h);
        let support0 = support_h.map(|h| (h, start(h)));
        let mut rest = RestWindow::new(s);
        let mut rocking = RestWindow::rocking(s);
        let mut rocking_in_place = false;
        let mut push = trial.push;
        let mut reason = Reason::NotSettled;
        let mut object_motion = Motion::default();
        let mut support_motion = Motion::default();
        for _ in 0..s.horizon_steps() {
            world.step();
            object_motion = motion_since(&world, object_h, &object0);
            if let Some(failure) = drift_failure(Role::Object, &object_motion, &object_limit) {
                reason = failure;
                break;
            }
            let mut states = [body_state(&world, object_h); 2];
            let mut bodies = 1;
            if let Some((h, support_start)) = &support0 {
                support_motion = motion_since(&world, *h, support_start);
                if let Some(failure) = drift_failure(Role::Support, &support_motion, &support_limit) {
                    reason = failure;
                    break;
                }
                states[1] = body_state(&world, *h);
                bodies = 2;
            }
            let at_rest = rest.observe(&states[..bodies]);
            rocking_in_place = rocking.observe(&states[..bodies]);
            // A pending push is given at rest, or once the bodies rock in place, so that a
            // rocking pose is pushed too before it can count as stable.
            if at_rest || (rocking_in_place && push.is_some()) {
                match push.take() {
                    Some(p) => {
                        world.push(object_h, &p.linear, &p.angular);
                        rest.restart_at(&[]);
                        rocking.restart_at(&[]);
                        rocking_in_place = false;
                    }
                    None => {
                        reason = Reason::Settled;
                        break;
                    }
                }
            }
        }
        if reason == Reason::NotSettled && rocking_in_place && push.is_none() && s.raw().rocking_max_translation > 0.0 {
            reason = Reason::Rocking;
        }
        let stable = reason.is_stable();
        let support_final = support_h.map_or_else(Pose::identity, |h| world.pose(h));
        let settled_object_in_support = support_final.inverse() * world.pose(object_h);
        let contacts_in_support = if !stable {
            Vec::new()
        } else {
            match support_h {
                Some(h) => world.contacts_in(h, object_h, r.contact_report_distance),
                None => {
                    let object_pose = world.pose(object_h);
                    world
                        .contacts_in(object_h, world.table(), r.contact_report_distance)
                        .into_iter()
                        .map(|p| object_pose * p)
                        .collect()
                }
            }
        };
        Ok(Verdict {
            stable,
            reason,
            object_motion,
            support_motion,
            settled_object_in_support,
            contacts_in_support,
            sim_time: Duration::from_secs_f64(world.time()),
        })
    }

    /// Judges a pose in `trials` trials (at least 1): trial 0 is [`Trial::nominal`], trial `k`
    /// is [`Trial::random`] with the RNG `seed::rng(seed, "judge-trial", k)`. Stable only if
    /// stable in every trial; stops at the first failing trial.
    pub fn judge_robust(
        &self,
        support: Option<&Shape>,
        object: &Shape,
        object_in_support: &Pose,
        trials: usize,
        seed: u64,
    ) -> Result<RobustVerdict, JudgeError> {
        let trials = trials.max(1);
        let mut verdicts = Vec::with_capacity(trials);
        for k in 0..trials {
            let trial = if k == 0 {
                Trial::nominal()
            } else {
                Trial::random(&self.settings, &mut seed::rng(seed, "judge-trial", k as u64))
            };
            let v = self.judge(support, object, object_in_support, &trial)?;
            let stable = v.stable;
            verdicts.push(v);
            if !stable {
                break;
            }
        }
        Ok(RobustVerdict {
            stable: verdicts.len() == trials && verdicts.iter().all(|v| v.stable),
            trials,
            verdicts,
        })
    }
}
