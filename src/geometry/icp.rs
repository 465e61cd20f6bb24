//! Rigid registration of a partial cloud to an object's model cloud: point-to-point ICP,
//! trimmed on request.
//!
//! **Owns:** [`IcpSettings`], [`register`] and the closed-form best rigid motion of matched
//! points ([`best_rigid_motion`], Kabsch by SVD). **Must not touch:** where the clouds come from.
//!
//! Both clouds are partial views, usually from different viewpoints, so matches go from the
//! observed cloud to the model (every observed point has a true counterpart on the object; model
//! points the new view does not see have none). Matches farther than `max_distance` never count;
//! a `trim` below 1 also drops all but the nearest fraction of the rest.
//!
//! Why no trim by default: a pose is often fixed along one direction by a few points only. A
//! mug lying on its side is fixed in roll by its handle alone (the wall matches itself at any
//! roll), and while the roll is off the handle's points are the ones that match worst, so a trim
//! of 0.8 drops exactly them: a synthetic mug rolled 11° (a test below) stays 12° off trimmed
//! and is recovered to 0.2° untrimmed. Convergence along such a direction is
//! slow (each iteration moves the pose part of the way), hence 100 iterations. Point to plane
//! was tried and not kept: it converges in fewer iterations, but on a flat spoon seen again from
//! where it lay it drifted 1.3 mm / 2.9° from the true pose (normals fitted to a noisy 2 mm thin
//! cloud point anywhere), against 0.4 mm / 0.8° untrimmed point to point.

use super::{PointIndex, Pose};
use nalgebra::{Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Parameters of [`register`]. Lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpSettings {
    /// Most iterations. Default 100.
    pub iterations: usize,
    /// Matches farther apart are never used, m. Default 0.03.
    pub max_distance: f64,
    /// Fraction of the nearest matches (within `max_distance`) used per iteration. Default 1:
    /// all of them (see the module doc).
    pub trim: f64,
    /// Stop when an iteration moves the pose less than this (translation, m; rotation, rad).
    /// Default 1e-5.
    pub tolerance: f64,
}

impl Default for IcpSettings {
    fn default() -> Self {
        IcpSettings {
            iterations: 100,
            max_distance: 0.03,
            trim: 1.0,
            tolerance: 1e-5,
        }
    }
}

/// The outcome of a registration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Registration {
    /// The model's pose in the observed cloud's frame (`object_in_world` when the model is in
    /// the object frame and the observation in the world).
    pub model_in_scene: Pose,
    /// RMS distance of the matches used in the last iteration, m.
    pub rms: f64,
    /// Matches used in the last iteration.
    pub matches: usize,
    /// Iterations run.
    pub iterations: usize,
}

/// Registers `observed` (scene frame) to `model` (model frame) starting from `initial`
/// (`model_in_scene`); `None` when fewer than 3 matches are ever found.
pub fn register(
    model: &[Point3<f32>],
    observed: &[Point3<f32>],
    initial: &Pose,
    settings: &IcpSettings,
) -> Option<Registration> {
    if model.len() < 3 || observed.len() < 3 {
        return None;
    }
    let index = PointIndex::new(model);
    let mut pose = *initial;
    let mut last = None;
    for iteration in 1..=settings.iterations.max(1) {
        let scene_in_model = pose.inverse();
        let mut matches: Vec<(f64, Point3<f64>, Point3<f64>)> = observed
            .iter()
            .filter_map(|p| {
                let q = scene_in_model * p.cast::<f64>();
                let (i, d) = index.nearest(&q.cast::<f32>())?;
                (f64::from(d) <= settings.max_distance).then(|| (f64::from(d), model[i].cast::<f64>(), q))
            })
            .collect();
        if matches.len() < 3 {
            return last;
        }
        matches.sort_by(|a, b| a.0.total_cmp(&b.0));
        matches.truncate(((matches.len() as f64 * settings.trim).ceil() as usize).max(3));
        let rms = (matches.iter().map(|m| m.0 * m.0).sum::<f64>() / matches.len() as f64).sqrt();
        // The motion taking the observed points (in the model frame) onto their model matches.
        let from: Vec<Point3<f64>> = matches.iter().map(|m| m.2).collect();
        let to: Vec<Point3<f64>> = matches.iter().map(|m| m.1).collect();
        let Some(correction) = best_rigid_motion(&from, &to) else {
            return last;
        };
        // Observed points map to the model by correction · pose⁻¹, so the new pose⁻¹ is that.
        pose = (correction * scene_in_model).inverse();
        last = Some(Registration {
            model_in_scene: pose,
            rms,
            matches: matches.len(),
            iterations: iteration,
        });
        if correction.translation.vector.norm() < settings.tolerance && correction.rotation.angle() < settings.tolerance
        {
            break;
        }
    }
    last
}

/// The rigid motion `T` minimising Σ |T · from\[i\] − to\[i\]|² (Kabsch); `None` for fewer than 3
/// pairs or mismatched lengths.
pub fn best_rigid_motion(from: &[Point3<f64>], to: &[Point3<f64>]) -> Option<Pose> {
    if from.len() < 3 || from.len() != to.len() {
        return None;
    }
    let n = from.len() as f64;
    let ca = from.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let cb = to.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let mut h = Matrix3::zeros();
    for (a, b) in from.iter().zip(to) {
        h += (a.coords - ca) * (b.coords - cb).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = Rotation3::from_matrix_unchecked(v_t.transpose() * d * u.transpose());
    let t = cb - r * ca;
    Some(Pose::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points on a 6 × 4 × 2 cm box's faces, 3 mm apart.
    fn box_points() -> Vec<Point3<f32>> {
        let mut pts = Vec::new();
        let h = [0.03f32, 0.02, 0.01];
        for axis in 0..3 {
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for sign in [-1.0f32, 1.0] {
                let (na, nb) = ((2.0 * h[a] / 0.003) as i32, (2.0 * h[b] / 0.003) as i32);
                for i in 0..=na {
                    for j in 0..=nb {
                        let mut p = [0.0f32; 3];
                        p[axis] = sign * h[axis];
                        p[a] = -h[a] + 0.003 * i as f32;
                        p[b] = -h[b] + 0.003 * j as f32;
                        pts.push(Point3::new(p[0], p[1], p[2]));
                    }
                }
            }
        }
        pts
    }

    #[test]
    fn kabsch_recovers_a_known_motion() {
        let from: Vec<Point3<f64>> = box_points().iter().map(|p| p.cast()).collect();
        let t = Pose::new(Vector3::new(0.1, -0.2, 0.05), Vector3::new(0.3, -0.2, 0.9));
        let to: Vec<Point3<f64>> = from.iter().map(|p| t * p).collect();
        let found = best_rigid_motion(&from, &to).unwrap();
        let d = crate::geometry::pose_delta(&found, &t);
        assert!(d.translation < 1e-9 && d.rotation < 1e-9, "{d:?}");
    }

    /// `n` points uniform on the faces of a 6 × 4 × 2 cm box whose outward normal has a
    /// positive dot with one of `faces` (all faces when empty).
    fn box_surface(n: usize, faces: &[Vector3<f64>], seed: u64) -> Vec<Point3<f32>> {
        use rand::Rng;
        let h = [0.03, 0.02, 0.01];
        let mut rng = crate::seed::rng(seed, "icp-test", 0);
        let mut out = Vec::new();
        while out.len() < n {
            let axis = rng.random_range(0..3);
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let mut normal = Vector3::zeros();
            normal[axis] = sign;
            if !faces.is_empty() && !faces.iter().any(|f| f.dot(&normal) > 0.5) {
                continue;
            }
            let mut p = Vector3::zeros();
            for k in 0..3 {
                p[k] = if k == axis {
                    sign * h[k]
                } else {
                    rng.random_range(-h[k]..h[k])
                };
            }
            out.push(Point3::from(p.cast::<f32>()));
        }
        out
    }

    #[test]
    fn a_partial_view_registers_to_the_model_from_a_nearby_start() {
        // The model: a first view's worth of the whole box; the observation: another sampling of
        // the three faces a camera above one corner sees, at the true pose.
        let model = box_surface(3000, &[], 1);
        let truth = Pose::new(Vector3::new(0.2, 0.1, 0.01), Vector3::new(0.0, 0.0, 1.1));
        let seen = box_surface(1500, &[Vector3::z(), Vector3::x(), Vector3::y()], 2);
        let observed: Vec<Point3<f32>> = seen.iter().map(|p| (truth * p.cast::<f64>()).cast()).collect();
        // A start a few millimetres and degrees off, as a placement prediction is.
        let start = Pose::new(Vector3::new(0.203, 0.097, 0.012), Vector3::new(0.0, 0.0, 1.05));
        let r = register(&model, &observed, &start, &IcpSettings::default()).unwrap();
        let d = crate::geometry::pose_delta(&r.model_in_scene, &truth);
        assert!(
            d.translation < 0.0015 && d.rotation < 0.02,
            "{d:?} after {} iterations",
            r.iterations
        );
        let before = crate::geometry::pose_delta(&start, &truth);
        assert!(d.translation < before.translation / 2.0 && d.rotation < before.rotation / 2.0);
        assert!(register(&model[..2], &observed, &start, &IcpSettings::default()).is_none());
    }

    /// `n` points on a mug lying on its side: a cylinder of radius 4 cm along x, 9 cm long, and
    /// a handle (a 3 × 1 × 1.2 cm block standing out of the wall on +z), those with an outward
    /// normal above `min_up` (a camera above sees its upper side).
    fn mug_on_its_side(n: usize, min_up: f64, seed: u64) -> Vec<Point3<f32>> {
        use rand::Rng;
        let mut rng = crate::seed::rng(seed, "icp-test", 1);
        let mut out = Vec::new();
        while out.len() < n {
            if rng.random_bool(0.85) {
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                if phi.sin() < min_up {
                    continue;
                }
                let x = rng.random_range(-0.045..0.045);
                out.push(Point3::new(
                    x as f32,
                    (0.04 * phi.cos()) as f32,
                    (0.04 * phi.sin()) as f32,
                ));
            } else {
                // The handle's top and sides.
                let (x, y) = (rng.random_range(-0.015..0.015), rng.random_range(-0.005..0.005));
                let z = if rng.random_bool(0.5) {
                    0.052
                } else {
                    rng.random_range(0.04..0.052)
                };
                let y = if z < 0.052 { 0.005f64.copysign(y) } else { y };
                out.push(Point3::new(x as f32, y as f32, z as f32));
            }
        }
        out
    }

    #[test]
    fn a_roll_that_only_the_handle_shows_is_recovered() {
        // The model from all around; the observation from above, the mug rolled 11° about its
        // axis from where it was predicted (the start).
        let model = mug_on_its_side(4000, -1.0, 3);
        let truth = Pose::new(Vector3::new(0.1, 0.0, 0.04), Vector3::new(11f64.to_radians(), 0.0, 0.0));
        let seen = mug_on_its_side(2000, -0.3, 4);
        let observed: Vec<Point3<f32>> = seen.iter().map(|p| (truth * p.cast::<f64>()).cast()).collect();
        let start = Pose::new(Vector3::new(0.1, 0.0, 0.04), Vector3::zeros());
        let r = register(&model, &observed, &start, &IcpSettings::default()).unwrap();
        let d = crate::geometry::pose_delta(&r.model_in_scene, &truth);
        assert!(
            d.rotation.to_degrees() < 2.0 && d.translation < 0.002,
            "{d:?} after {} iterations",
            r.iterations
        );
    }
}
