//! The rapier3d adapter of the stability judge: turns shapes into rigid bodies and builds the
//! table-top world (a thick fixed slab whose top is z = 0, gravity −z).
//!
//! **Owns:** the mapping of [`JudgeSettings`] onto rapier's `IntegrationParameters`, the
//! [`BodyModel`] (one compound collider of a shape's convex parts, plus the hulls for overlap
//! queries), and [`TableWorld`], the world one judgement steps. It is the only judge file that
//! names rapier or parry types; nalgebra ↔ glam conversions go through `geometry::glam_adapter`.
//! **Must not touch:** the judging protocol (thresholds, rest rule, trials: `sim::judge`),
//! cameras, files.
//!
//! **Main types:** [`BodyModel`], [`TableWorld`], [`BodyHandle`], [`PhysicsError`].

use crate::geometry::Pose;
use crate::geometry::glam_adapter::{from_glam_point, from_glam_pose, from_glam_vector, to_glam_point, to_glam_pose};
use crate::shapes::Shape;
use crate::sim::settings::{FrictionCombine, FrictionModel, JudgeSettings};
use nalgebra::{Point3, Vector3};
use rapier3d::prelude as rp;
use rapier3d::prelude::{ColliderBuilder, RigidBodyBuilder, SharedShape};

/// Half extent of the table slab in x and y, m.
const TABLE_HALF_EXTENT: f32 = 2.0;
/// Half thickness of the table slab, m (its top is z = 0).
const TABLE_HALF_THICKNESS: f32 = 0.5;

/// Errors of the physics adapter.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PhysicsError {
    /// The shape has no convex part at all.
    #[error("shape `{shape}` has no convex parts, expected at least one")]
    NoParts {
        /// The shape's name.
        shape: String,
    },
    /// A part whose points have no 3-D convex hull (fewer than 4 points, coplanar, or non-finite).
    #[error("shape `{shape}`: convex part {part} ({points} points) has no 3-d convex hull")]
    DegeneratePart {
        /// The shape's name.
        shape: String,
        /// Index of the part.
        part: usize,
        /// Its number of points.
        points: usize,
    },
    /// A part's density is not a finite positive number.
    #[error("shape `{shape}`: convex part {part} has density {density} kg/m³, expected a finite value > 0")]
    BadDensity {
        /// The shape's name.
        shape: String,
        /// Index of the part.
        part: usize,
        /// The density found.
        density: f64,
    },
}

/// A shape ready for rapier: one compound collider of its convex hulls (shape frame), the mass
/// properties of the parts at their own densities, and the hulls' vertices for the ground-overlap
/// test. Build once, reuse for every pose.
#[derive(Clone)]
pub struct BodyModel {
    name: String,
    compound: SharedShape,
    hulls: Vec<SharedShape>,
    vertices: Vec<Point3<f64>>,
    /// `part_ranges[i]` is hull i's slice of `vertices`.
    part_ranges: Vec<std::ops::Range<usize>>,
    mass: rp::MassProperties,
}

/// An overlap between two bodies and the depth it may reach before it counts as a penetration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlap {
    /// How deep the pieces overlap, m.
    pub depth: f64,
    /// The most this contact may overlap: the tolerance, or less where a piece is thinner than
    /// that along the contact normal, m.
    pub limit: f64,
}

impl Overlap {
    /// Whether the overlap is deeper than its limit.
    pub fn exceeds(&self) -> bool {
        self.depth > self.limit
    }
}

impl std::fmt::Debug for BodyModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BodyModel")
            .field("name", &self.name)
            .field("parts", &self.hulls.len())
            .field("mass", &self.mass.mass())
            .finish()
    }
}

impl BodyModel {
    /// Builds the compound of `shape.parts` (each part the convex hull of its points, at its own
    /// density).
    pub fn new(shape: &Shape) -> Result<BodyModel, PhysicsError> {
        if shape.parts.is_empty() {
            return Err(PhysicsError::NoParts {
                shape: shape.name.clone(),
            });
        }
        let mut hulls = Vec::with_capacity(shape.parts.len());
        let mut vertices = Vec::new();
        let mut part_ranges = Vec::with_capacity(shape.parts.len());
        let mut mass = rp::MassProperties::default();
        for (i, part) in shape.parts.iter().enumerate() {
            if !(part.density.is_finite() && part.density > 0.0) {
                return Err(PhysicsError::BadDensity {
                    shape: shape.name.clone(),
                    part: i,
                    density: part.density,
                });
            }
            let degenerate = || PhysicsError::DegeneratePart {
                shape: shape.name.clone(),
                part: i,
                points: part.vertices.len(),
            };
            if part.vertices.len() < 4 || part.vertices.iter().any(|p| !p.coords.iter().all(|c| c.is_finite())) {
                return Err(degenerate());
            }
            let points: Vec<rp::Vector> = part.vertices.iter().map(to_glam_point).collect();
            let hull = SharedShape::convex_hull(&points).ok_or_else(degenerate)?;
            let poly = hull.as_convex_polyhedron().ok_or_else(degenerate)?;
            let start = vertices.len();
            vertices.extend(poly.points().iter().map(|p| from_glam_point(*p)));
            part_ranges.push(start..vertices.len());
            mass += hull.mass_properties(part.density as f32);
            hulls.push(hull);
        }
        let compound = SharedShape::compound(hulls.iter().map(|h| (rp::Pose::IDENTITY, h.clone())).collect());
        Ok(BodyModel {
            name: shape.name.clone(),
            compound,
            hulls,
            vertices,
            part_ranges,
            mass,
        })
    }

    /// The shape's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of convex parts.
    pub fn part_count(&self) -> usize {
        self.hulls.len()
    }

    /// How deep the body, at `self_in_world`, sinks below the table top z = 0, m (0 if not).
    pub fn table_penetration(&self, self_in_world: &Pose) -> f64 {
        let lowest = self
            .vertices
            .iter()
            .map(|p| (self_in_world * p).z)
            .fold(f64::INFINITY, f64::min);
        (-lowest).max(0.0)
    }

    /// Width of hull `part`, at `self_in_world`, along the world direction `normal` (unit), m.
    fn part_width_along(&self, part: usize, self_in_world: &Pose, normal: &Vector3<f64>) -> f64 {
        let local = self_in_world.rotation.inverse() * normal;
        let (lo, hi) = self.vertices[self.part_ranges[part].clone()]
            .iter()
            .map(|p| p.coords.dot(&local))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| (lo.min(d), hi.max(d)));
        hi - lo
    }

    /// The overlap of `self` at `self_in_world` with the table top and with `other` that most
    /// exceeds its limit (`None` if nothing overlaps). A contact's limit is `tolerance`, or the
    /// width of the thinner of its two pieces along the contact normal when that is smaller: an
    /// overlap deeper than a piece is wide cannot be that piece resting against the other's
    /// surface, it has gone through (a 2 mm spoon handle through a mug wall just below the rim).
    /// The table is a thick slab, so only the object piece's width counts there.
    pub fn worst_overlap(
        &self,
        self_in_world: &Pose,
        other: Option<(&BodyModel, &Pose)>,
        tolerance: f64,
    ) -> Option<Overlap> {
        let mut worst: Option<Overlap> = None;
        let mut consider = |o: Overlap| {
            let score = |o: &Overlap| o.depth - o.limit;
            if worst.as_ref().is_none_or(|w| score(&o) > score(w)) {
                worst = Some(o);
            }
        };
        let up = Vector3::z();
        for part in 0..self.hulls.len() {
            let lowest = self.vertices[self.part_ranges[part].clone()]
                .iter()
                .map(|p| (self_in_world * p).z)
                .fold(f64::INFINITY, f64::min);
            if lowest < 0.0 {
                let width = self.part_width_along(part, self_in_world, &up);
                consider(Overlap {
                    depth: -lowest,
                    limit: tolerance.min(width),
                });
            }
        }
        let Some((other, other_in_world)) = other else {
            return worst;
        };
        let a_pose = to_glam_pose(self_in_world);
        let b_pose = to_glam_pose(other_in_world);
        let b_aabbs: Vec<_> = other.hulls.iter().map(|h| h.compute_aabb(&b_pose)).collect();
        for (ia, a) in self.hulls.iter().enumerate() {
            let a_aabb = a.compute_aabb(&a_pose);
            for (ib, (b, b_aabb)) in other.hulls.iter().zip(&b_aabbs).enumerate() {
                if !rapier3d::parry::bounding_volume::BoundingVolume::intersects(&a_aabb, b_aabb) {
                    continue;
                }
                let Ok(Some(c)) = rapier3d::parry::query::contact(&a_pose, a.as_ref(), &b_pose, b.as_ref(), 0.0) else {
                    continue;
                };
                if c.dist >= 0.0 {
                    continue;
                }
                let normal = from_glam_vector(c.normal1);
                let Some(normal) = normal.try_normalize(1e-12) else {
                    continue;
                };
                let width = self
                    .part_width_along(ia, self_in_world, &normal)
                    .min(other.part_width_along(ib, other_in_world, &normal));
                consider(Overlap {
                    depth: -(c.dist as f64),
                    limit: tolerance.min(width),
                });
            }
        }
        worst
    }

    /// The deepest overlap between any part of `self` at `self_in_world` and any part of `other`
    /// at `other_in_world`, m (0 if they do not overlap).
    pub fn penetration_with(&self, self_in_world: &Pose, other: &BodyModel, other_in_world: &Pose) -> f64 {
        let a_pose = to_glam_pose(self_in_world);
        let b_pose = to_glam_pose(other_in_world);
        let b_aabbs: Vec<_> = other.hulls.iter().map(|h| h.compute_aabb(&b_pose)).collect();
        let mut deepest = 0.0f64;
        for a in &self.hulls {
            let a_aabb = a.compute_aabb(&a_pose);
            for (b, b_aabb) in other.hulls.iter().zip(&b_aabbs) {
                if !rapier3d::parry::bounding_volume::BoundingVolume::intersects(&a_aabb, b_aabb) {
                    continue;
                }
                if let Ok(Some(c)) = rapier3d::parry::query::contact(&a_pose, a.as_ref(), &b_pose, b.as_ref(), 0.0) {
                    deepest = deepest.max(-(c.dist as f64));
                }
            }
        }
        deepest
    }
}

/// A body in a [`TableWorld`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BodyHandle {
    body: rp::RigidBodyHandle,
    collider: rp::ColliderHandle,
}

/// Per-body material of one trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Friction coefficient of the body's collider.
    pub friction: f64,
    /// Factor on the shape's mass and inertia (the centre of mass is unchanged).
    pub mass_scale: f64,
}

/// A rapier world with the table (a fixed slab, top at z = 0) and the bodies added to it; z up,
/// gravity −9.81 m/s² along z, sleeping and CCD off.
pub struct TableWorld {
    world: rp::PhysicsWorld,
    combine: rp::CoefficientCombineRule,
    restitution: f32,
    damping: (f32, f32),
    skin: f32,
    steps: u64,
    steps_per_second: u32,
    table: BodyHandle,
}

/// rapier's combine rule for the judge's friction-combine setting.
pub(crate) fn combine_rule(c: FrictionCombine) -> rp::CoefficientCombineRule {
    match c {
        FrictionCombine::Multiply => rp::CoefficientCombineRule::Multiply,
        FrictionCombine::Average => rp::CoefficientCombineRule::Average,
        FrictionCombine::Min => rp::CoefficientCombineRule::Min,
        FrictionCombine::Max => rp::CoefficientCombineRule::Max,
    }
}

/// `m` with mass and inertia multiplied by `factor`.
fn scaled(m: &rp::MassProperties, factor: f32) -> rp::MassProperties {
    rp::MassProperties::with_principal_inertia_frame(
        m.local_com,
        m.mass() * factor,
        m.principal_inertia() * factor,
        m.principal_inertia_local_frame,
    )
}

/// rapier's integration parameters for `settings` (lengths are converted to normalised values by
/// dividing by `length_unit`).
pub fn integration_parameters(settings: &JudgeSettings) -> rp::IntegrationParameters {
    let r = settings.raw();
    let unit = r.length_unit as f32;
    let mut p = rp::IntegrationParameters {
        dt: 1.0 / r.steps_per_second as f32,
        num_solver_iterations: r.solver_iterations as usize,
        num_internal_pgs_iterations: r.internal_pgs_iterations as usize,
        num_internal_stabilization_iterations: r.stabilization_iterations as usize,
        length_unit: unit,
        normalized_allowed_linear_error: r.allowed_linear_error as f32 / unit,
        normalized_prediction_distance: r.prediction_distance as f32 / unit,
        normalized_max_corrective_velocity: r.max_corrective_velocity as f32 / unit,
        contact_recycling: r.contact_recycling,
        normalized_contact_recycle_distance: r.contact_recycle_distance as f32 / unit,
        max_ccd_substeps: 0,
        friction_model: match r.friction_model {
            FrictionModel::Coulomb => rp::FrictionModel::Coulomb,
            FrictionModel::Simplified => rp::FrictionModel::Simplified,
        },
        ..Default::default()
    };
    p.min_ccd_dt = p.dt / 100.0;
    p.contact_softness =
        rp::SpringCoefficients::new(r.contact_natural_frequency as f32, r.contact_damping_ratio as f32);
    p.static_contact_softness = rp::SpringCoefficients::new(
        r.ground_contact_natural_frequency as f32,
        r.contact_damping_ratio as f32,
    );
    p
}

impl TableWorld {
    /// An empty table-top world stepping with `settings`, the table's friction coefficient
    /// `friction_ground` times `ground_friction_scale`.
    pub fn new(settings: &JudgeSettings, ground_friction_scale: f64) -> TableWorld {
        let r = settings.raw();
        let mut world = rp::PhysicsWorld {
            gravity: rp::Vector::new(0.0, 0.0, -9.81),
            integration_parameters: integration_parameters(settings),
            ..Default::default()
        };
        let combine = combine_rule(r.friction_combine);
        let restitution = r.restitution as f32;
        let (body, collider) = world.insert(
            RigidBodyBuilder::fixed().translation(rp::Vector::new(0.0, 0.0, -TABLE_HALF_THICKNESS)),
            ColliderBuilder::cuboid(TABLE_HALF_EXTENT, TABLE_HALF_EXTENT, TABLE_HALF_THICKNESS)
                .friction((r.friction_ground * ground_friction_scale) as f32)
                .friction_combine_rule(combine)
                .restitution(restitution)
                .restitution_combine_rule(rp::CoefficientCombineRule::Max),
        );
        TableWorld {
            world,
            combine,
            restitution,
            damping: (r.linear_damping as f32, r.angular_damping as f32),
            skin: r.contact_skin as f32,
            steps: 0,
            steps_per_second: r.steps_per_second,
            table: BodyHandle { body, collider },
        }
    }

    /// The table (fixed). Its body frame is the world frame shifted down by the slab's half
    /// thickness (0.5 m), so [`TableWorld::contacts_in`] with the table first gives points at
    /// z ≈ +0.5 in that frame; use [`TableWorld::pose`] of the table to map them to the world.
    pub fn table(&self) -> BodyHandle {
        self.table
    }

    /// Adds `model` as a dynamic body at `body_in_world`, at rest.
    pub fn add_dynamic(&mut self, model: &BodyModel, body_in_world: &Pose, material: Material) -> BodyHandle {
        let (body, collider) = self.world.insert(
            RigidBodyBuilder::dynamic()
                .pose(to_glam_pose(body_in_world))
                .can_sleep(false)
                .ccd_enabled(false)
                .linear_damping(self.damping.0)
                .angular_damping(self.damping.1),
            ColliderBuilder::new(model.compound.clone())
                .mass_properties(scaled(&model.mass, material.mass_scale as f32))
                .contact_skin(self.skin)
                .friction(material.friction as f32)
                .friction_combine_rule(self.combine)
                .restitution(self.restitution)
                .restitution_combine_rule(rp::CoefficientCombineRule::Max),
        );
        BodyHandle { body, collider }
    }

    /// Advances the world by one time step.
    pub fn step(&mut self) {
        self.world.step();
        self.steps += 1;
    }

    /// Simulated time since the world was built, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 / self.steps_per_second as f64
    }

    fn body(&self, h: BodyHandle) -> &rp::RigidBody {
        &self.world.bodies[h.body]
    }

    /// The body's frame in the world.
    pub fn pose(&self, h: BodyHandle) -> Pose {
        from_glam_pose(self.body(h).position())
    }

    /// The body's centre of mass in the world, m.
    pub fn center_of_mass(&self, h: BodyHandle) -> Point3<f64> {
        from_glam_point(self.body(h).center_of_mass())
    }

    /// Velocity of the centre of mass, m/s (world axes).
    pub fn linear_velocity(&self, h: BodyHandle) -> Vector3<f64> {
        from_glam_vector(self.body(h).linvel())
    }

    /// Angular velocity, rad/s (world axes).
    pub fn angular_velocity(&self, h: BodyHandle) -> Vector3<f64> {
        from_glam_vector(self.body(h).angvel())
    }

    /// The body's mass, kg.
    pub fn mass(&self, h: BodyHandle) -> f64 {
        self.body(h).mass() as f64
    }

    /// Adds `linear` (m/s) and `angular` (rad/s, world axes) to the body's velocity.
    pub fn push(&mut self, h: BodyHandle, linear: &Vector3<f64>, angular: &Vector3<f64>) {
        let body = &mut self.world.bodies[h.body];
        let v = body.linvel() + crate::geometry::glam_adapter::to_glam_vector(linear);
        let w = body.angvel() + crate::geometry::glam_adapter::to_glam_vector(angular);
        body.set_linvel(v, true);
        body.set_angvel(w, true);
    }

    /// The contact points between `a` and `b` whose separation is at most `max_distance` (m),
    /// as points on `a`'s surface in `a`'s frame.
    pub fn contacts_in(&self, a: BodyHandle, b: BodyHandle, max_distance: f64) -> Vec<Point3<f64>> {
        let Some(pair) = self.world.narrow_phase.contact_pair(a.collider, b.collider) else {
            return Vec::new();
        };
        let a_first = pair.collider1 == a.collider;
        let mut out = Vec::new();
        for m in pair.manifolds() {
            let sub_pose = if a_first { m.subshape_pos1() } else { m.subshape_pos2() };
            for c in &m.points {
                if c.dist as f64 > max_distance {
                    continue;
                }
                let local = if a_first { c.local_p1 } else { c.local_p2 };
                let p = sub_pose.map_or(local, |s| s.transform_point(local));
                out.push(from_glam_point(p));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(name: &str, half: f64) -> Shape {
        Shape::cuboid(name, Vector3::repeat(half), 1000.0).unwrap()
    }

    #[test]
    fn bad_shapes_are_errors_not_panics() {
        let mut s = cube("c", 0.02);
        s.parts[0].vertices.truncate(3);
        assert!(matches!(
            BodyModel::new(&s),
            Err(PhysicsError::DegeneratePart { part: 0, .. })
        ));
        s.parts.clear();
        assert!(matches!(BodyModel::new(&s), Err(PhysicsError::NoParts { .. })));
        let mut s = cube("c", 0.02);
        s.parts[0].density = 0.0;
        assert!(matches!(BodyModel::new(&s), Err(PhysicsError::BadDensity { .. })));
    }

    #[test]
    fn overlap_depths_are_measured() {
        let m = BodyModel::new(&cube("c", 0.02)).unwrap();
        let below = Pose::translation(0.0, 0.0, -0.005);
        assert!((m.table_penetration(&below) - 0.005).abs() < 1e-9);
        assert_eq!(m.table_penetration(&Pose::identity()), 0.0);
        let other = Pose::translation(0.03, 0.0, 0.0);
        assert!((m.penetration_with(&Pose::identity(), &m, &other) - 0.01).abs() < 1e-4);
        let apart = Pose::translation(0.05, 0.0, 0.0);
        assert_eq!(m.penetration_with(&Pose::identity(), &m, &apart), 0.0);
    }

    #[test]
    fn a_cube_falls_onto_the_table_and_mass_follows_density() {
        let settings = JudgeSettings::default();
        let m = BodyModel::new(&cube("c", 0.02)).unwrap();
        let mut w = TableWorld::new(&settings, 1.0);
        let mat = Material {
            friction: 0.7,
            mass_scale: 2.0,
        };
        let h = w.add_dynamic(&m, &Pose::translation(0.0, 0.0, 0.05), mat);
        for _ in 0..240 {
            w.step();
        }
        assert!((w.mass(h) - 2.0 * 1000.0 * 0.04f64.powi(3)).abs() < 1e-4);
        let z = w.pose(h).translation.vector.z;
        assert!(z.abs() < 1e-3, "cube rests at z = {z}");
        assert!((w.time() - 1.0).abs() < 1e-12);
        // Cube–table contacts: under the cube's bottom face, on the table top z = 0.
        let cube_in_world = w.pose(h);
        let on_cube = w.contacts_in(h, w.table(), 0.002);
        assert!(on_cube.len() >= 4, "{on_cube:?}");
        for p in &on_cube {
            let p = cube_in_world * p;
            assert!(p.z.abs() < 1e-3 && p.x.abs() < 0.021 && p.y.abs() < 0.021, "{p:?}");
        }
        // The same contacts on the table's surface, in the table body's frame (top at z = +half
        // thickness there).
        let on_table = w.contacts_in(w.table(), h, 0.002);
        assert_eq!(on_table.len(), on_cube.len());
        for p in &on_table {
            let z = p.z - TABLE_HALF_THICKNESS as f64;
            assert!(z.abs() < 1e-3 && p.x.abs() < 0.021 && p.y.abs() < 0.021, "{p:?}");
        }
    }
}
