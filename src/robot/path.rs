//! Collision-free joint-space paths: the straight line when it is free, else RRT-Connect, then
//! random shortcuts.
//!
//! **Owns:** [`PathSettings`], the segment check at a fixed joint resolution, the bidirectional
//! tree search and the shortcut smoothing. **Must not touch:** what "free" means: the caller
//! passes a validity test (collision, limits), so this module knows no geometry; timing (see
//! `timing`).
//!
//! **Main types:** [`PathSettings`], [`PathError`], [`plan_path`].
//!
//! A segment counts as free when every configuration on it, at most [`PathSettings::resolution`]
//! apart in every joint, passes the test. Random samples are drawn uniformly in the joint box
//! around start and goal widened by [`PathSettings::sample_margin`] and clipped to the limits:
//! with ±2π limits the full box holds mostly configurations that wind the wrist around, which
//! only slow the search down. Everything random flows from the caller's RNG.

use super::Joints;
use crate::seed::Rng;
use rand::Rng as _;

/// Settings of [`plan_path`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSettings {
    /// Largest joint change between two checked configurations of a segment, rad (default
    /// 0.02 rad: a point 1 m from the axis moves 2 cm).
    pub resolution: f64,
    /// Longest extension of a tree towards a sample, rad in the joint-space Euclidean norm
    /// (default 0.5).
    pub step: f64,
    /// Tree extensions before the search gives up (default 4000).
    pub max_iterations: usize,
    /// Widening of the start–goal joint box where samples are drawn, rad (default π).
    pub sample_margin: f64,
    /// Random shortcut attempts on the found path (default 100; 0 keeps the raw path).
    pub shortcut_attempts: usize,
}

impl Default for PathSettings {
    fn default() -> Self {
        PathSettings {
            resolution: 0.02,
            step: 0.5,
            max_iterations: 4000,
            sample_margin: std::f64::consts::PI,
            shortcut_attempts: 100,
        }
    }
}

/// Why no path was returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PathError {
    /// The start configuration fails the validity test.
    #[error("the start configuration {q:?} is in collision or outside the limits")]
    StartInvalid {
        /// The start.
        q: Joints,
    },
    /// The goal configuration fails the validity test.
    #[error("the goal configuration {q:?} is in collision or outside the limits")]
    GoalInvalid {
        /// The goal.
        q: Joints,
    },
    /// A configuration or limit is NaN or infinite.
    #[error("{what}, joint {joint} is {value}, expected a finite angle (rad)")]
    NonFinite {
        /// `start`, `goal`, `lower limit` or `upper limit`.
        what: &'static str,
        /// Joint index.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// A setting is out of its range.
    #[error("path setting {field} = {value}, expected {expected}")]
    BadSetting {
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
    /// The search used its iteration budget without connecting start and goal.
    #[error("no collision-free path found in {iterations} tree extensions ({nodes} configurations explored)")]
    NotFound {
        /// Extensions tried.
        iterations: usize,
        /// Nodes in both trees.
        nodes: usize,
    },
}

/// A tree of configurations; `parent[i]` is the index `i` was reached from (the root has none).
struct Tree {
    nodes: Vec<Joints>,
    parent: Vec<Option<usize>>,
}

impl Tree {
    fn new(root: Joints) -> Tree {
        Tree {
            nodes: vec![root],
            parent: vec![None],
        }
    }

    fn nearest(&self, q: &Joints) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = distance_squared(n, q);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }

    fn add(&mut self, q: Joints, parent: usize) -> usize {
        self.nodes.push(q);
        self.parent.push(Some(parent));
        self.nodes.len() - 1
    }

    /// The configurations from the root to `i`.
    fn branch(&self, mut i: usize) -> Vec<Joints> {
        let mut out = vec![self.nodes[i]];
        while let Some(p) = self.parent[i] {
            out.push(self.nodes[p]);
            i = p;
        }
        out.reverse();
        out
    }
}

fn distance_squared(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Whether every configuration on the straight segment `a → b` (endpoints excluded, they are
/// checked by whoever made them) passes `is_free`, at `resolution` rad per joint.
pub fn segment_is_free(a: &Joints, b: &Joints, resolution: f64, is_free: &mut impl FnMut(&Joints) -> bool) -> bool {
    let span = a.iter().zip(b).map(|(x, y)| (y - x).abs()).fold(0.0, f64::max);
    let steps = (span / resolution).ceil().max(1.0) as usize;
    // Coarse-to-fine order (midpoints first) finds a collision sooner on average.
    let mut order: Vec<usize> = (1..steps).collect();
    order.sort_by_key(|&k| (k.trailing_zeros() as i64).wrapping_neg());
    order.into_iter().all(|k| {
        let s = k as f64 / steps as f64;
        is_free(&std::array::from_fn(|j| a[j] + s * (b[j] - a[j])))
    })
}

/// The configuration at most `step` from `from` towards `to`.
fn steer(from: &Joints, to: &Joints, step: f64) -> Joints {
    let d = distance_squared(from, to).sqrt();
    if d <= step {
        return *to;
    }
    let s = step / d;
    std::array::from_fn(|j| from[j] + s * (to[j] - from[j]))
}

/// Grows `tree` from its node nearest `target` towards it by one step; the new node's index, or
/// `None` when the step is blocked.
fn extend(
    tree: &mut Tree,
    target: &Joints,
    settings: &PathSettings,
    is_free: &mut impl FnMut(&Joints) -> bool,
) -> Option<usize> {
    let near = tree.nearest(target);
    let from = tree.nodes[near];
    let new = steer(&from, target, settings.step);
    (is_free(&new) && segment_is_free(&from, &new, settings.resolution, is_free)).then(|| tree.add(new, near))
}

/// Extends `tree` towards `target` until it reaches it (`Some(index)` of the node equal to
/// `target`) or is blocked (`None`).
fn connect(
    tree: &mut Tree,
    target: &Joints,
    settings: &PathSettings,
    is_free: &mut impl FnMut(&Joints) -> bool,
) -> Option<usize> {
    loop {
        let i = extend(tree, target, settings, is_free)?;
        if tree.nodes[i] == *target {
            return Some(i);
        }
    }
}

/// A free joint path from `start` to `goal` inside `[lower, upper]`, as waypoints (the first is
/// `start`, the last `goal`); consecutive waypoints are joined by free straight segments.
/// `is_free` is the caller's validity test (collision and limits); it is called many times, so
/// it should be fast.
pub fn plan_path(
    start: &Joints,
    goal: &Joints,
    lower: &Joints,
    upper: &Joints,
    settings: &PathSettings,
    rng: &mut Rng,
    mut is_free: impl FnMut(&Joints) -> bool,
) -> Result<Vec<Joints>, PathError> {
    check_inputs(start, goal, lower, upper, settings)?;
    if !is_free(start) {
        return Err(PathError::StartInvalid { q: *start });
    }
    if !is_free(goal) {
        return Err(PathError::GoalInvalid { q: *goal });
    }
    if segment_is_free(start, goal, settings.resolution, &mut is_free) {
        return Ok(vec![*start, *goal]);
    }
    let (lo, hi): (Joints, Joints) = (
        std::array::from_fn(|j| (start[j].min(goal[j]) - settings.sample_margin).max(lower[j])),
        std::array::from_fn(|j| (start[j].max(goal[j]) + settings.sample_margin).min(upper[j])),
    );
    let (mut a, mut b) = (Tree::new(*start), Tree::new(*goal));
    let mut a_is_start = true;
    for _ in 0..settings.max_iterations {
        let sample: Joints = std::array::from_fn(|j| {
            if hi[j] > lo[j] {
                rng.random_range(lo[j]..hi[j])
            } else {
                lo[j]
            }
        });
        if let Some(new) = extend(&mut a, &sample, settings, &mut is_free) {
            let target = a.nodes[new];
            if let Some(meet) = connect(&mut b, &target, settings, &mut is_free) {
                let (from_a, from_b) = (a.branch(new), b.branch(meet));
                let (mut s, g) = if a_is_start { (from_a, from_b) } else { (from_b, from_a) };
                // s ends at the meeting node and g at it too: join them once.
                s.pop();
                s.extend(g.into_iter().rev());
                return Ok(shortcut(s, settings, rng, &mut is_free));
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    Err(PathError::NotFound {
        iterations: settings.max_iterations,
        nodes: a.nodes.len() + b.nodes.len(),
    })
}

/// Random shortcuts: join two random waypoints directly when the segment between them is free.
fn shortcut(
    mut path: Vec<Joints>,
    settings: &PathSettings,
    rng: &mut Rng,
    is_free: &mut impl FnMut(&Joints) -> bool,
) -> Vec<Joints> {
    for _ in 0..settings.shortcut_attempts {
        if path.len() <= 2 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if segment_is_free(&path[i], &path[j], settings.resolution, is_free) {
            path.drain(i + 1..j);
        }
    }
    path
}

fn check_inputs(
    start: &Joints,
    goal: &Joints,
    lower: &Joints,
    upper: &Joints,
    settings: &PathSettings,
) -> Result<(), PathError> {
    for (what, q) in [
        ("start", start),
        ("goal", goal),
        ("lower limit", lower),
        ("upper limit", upper),
    ] {
        if let Some((joint, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PathError::NonFinite { what, joint, value });
        }
    }
    let positive = [
        ("resolution", settings.resolution),
        ("step", settings.step),
        ("sample_margin", settings.sample_margin),
    ];
    for (field, value) in positive {
        if !(value.is_finite() && value > 0.0) {
            return Err(PathError::BadSetting {
                field,
                value,
                expected: "a finite value > 0 (rad)",
            });
        }
    }
    if settings.resolution > settings.step {
        return Err(PathError::BadSetting {
            field: "resolution",
            value: settings.resolution,
            expected: "at most `step`",
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOWER: Joints = [-std::f64::consts::TAU; 6];
    const UPPER: Joints = [std::f64::consts::TAU; 6];

    /// A wall in joint space: joint 0 in (−0.2, 0.2) is blocked unless joint 1 is above 1.0.
    fn wall(q: &Joints) -> bool {
        !(q[0].abs() < 0.2 && q[1] < 1.0)
    }

    fn assert_free_path(path: &[Joints], start: &Joints, goal: &Joints, settings: &PathSettings) {
        assert_eq!(path.first(), Some(start));
        assert_eq!(path.last(), Some(goal));
        for pair in path.windows(2) {
            assert!(wall(&pair[0]) && wall(&pair[1]));
            assert!(segment_is_free(
                &pair[0],
                &pair[1],
                settings.resolution / 4.0,
                &mut wall
            ));
        }
    }

    #[test]
    fn a_free_straight_line_is_returned_as_is() {
        let (s, g) = ([0.5, 0.0, 0.0, 0.0, 0.0, 0.0], [1.5, -1.0, 0.3, 0.0, 0.2, 0.0]);
        let mut rng = crate::seed::rng(0, "path", 0);
        let path = plan_path(&s, &g, &LOWER, &UPPER, &PathSettings::default(), &mut rng, wall).unwrap();
        assert_eq!(path, vec![s, g]);
    }

    #[test]
    fn rrt_connect_goes_around_a_wall_deterministically() {
        let (s, g) = ([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let settings = PathSettings::default();
        let run = |seed| {
            let mut rng = crate::seed::rng(seed, "path", 0);
            plan_path(&s, &g, &LOWER, &UPPER, &settings, &mut rng, wall).unwrap()
        };
        let path = run(1);
        assert!(path.len() > 2, "the straight line crosses the wall");
        assert_free_path(&path, &s, &g, &settings);
        assert!(path.iter().any(|q| q[1] >= 1.0), "must pass over the wall");
        assert_eq!(path, run(1), "same seed, same path");
    }

    #[test]
    fn blocked_ends_and_enclosed_goals_are_reported() {
        let settings = PathSettings {
            max_iterations: 200,
            ..PathSettings::default()
        };
        let mut rng = crate::seed::rng(0, "path", 0);
        let inside = [0.0; 6];
        let outside = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(matches!(
            plan_path(&inside, &outside, &LOWER, &UPPER, &settings, &mut rng, wall),
            Err(PathError::StartInvalid { .. })
        ));
        assert!(matches!(
            plan_path(&outside, &inside, &LOWER, &UPPER, &settings, &mut rng, wall),
            Err(PathError::GoalInvalid { .. })
        ));
        // A goal enclosed by a shell |q| in (0.3, 0.5) cannot be reached.
        let shell = |q: &Joints| {
            let r = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            !(0.3..0.5).contains(&r)
        };
        assert!(matches!(
            plan_path(&[0.0; 6], &[1.0; 6], &LOWER, &UPPER, &settings, &mut rng, shell),
            Err(PathError::NotFound { iterations: 200, .. })
        ));
        let mut nan = [0.0; 6];
        nan[2] = f64::NAN;
        assert!(matches!(
            plan_path(&nan, &outside, &LOWER, &UPPER, &settings, &mut rng, wall),
            Err(PathError::NonFinite {
                what: "start",
                joint: 2,
                ..
            })
        ));
        let bad = PathSettings {
            resolution: 0.0,
            ..settings
        };
        assert!(matches!(
            plan_path(&outside, &outside, &LOWER, &UPPER, &bad, &mut rng, wall),
            Err(PathError::BadSetting {
                field: "resolution",
                ..
            })
        ));
    }

    #[test]
    fn segment_check_sees_a_thin_obstacle() {
        // A slab 0.03 rad thick in joint 5 is caught at 0.02 rad resolution.
        let mut slab = |q: &Joints| !(0.40..0.43).contains(&q[5]);
        assert!(!segment_is_free(
            &[0.0; 6],
            &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            0.02,
            &mut slab
        ));
        assert!(segment_is_free(
            &[0.0; 6],
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.39],
            0.02,
            &mut slab
        ));
    }
}
