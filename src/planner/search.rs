//! The searches over the regrasp graph: best-first (the default) and the paper's depth-first.
//!
//! **Owns:** [`SearchKind`], the search loops and their budgets, [`Found`], [`NoPlan`] (why a
//! search failed) and [`SearchStats`]. **Must not touch:** how edges are checked (see
//! [`super::graph`]).
//!
//! Best-first is a uniform-cost search on the lexicographic cost (pick-and-place steps, moves of
//! objects other than the target, motion cost), the motion cost being the summed joint-space
//! distance (rad, wrapped) of the arm from configuration to configuration. Successors are
//! generated lazily: expanding a node queues one *group* per (object, support) with its
//! children's lower bound as key; a group is turned into child nodes (placement queries, edge
//! checks) only when it reaches the front of the queue. So a goal one step away is returned
//! before any other object's placements are ever queried, and the first goal popped is optimal.
//! Ties break by insertion order, so the result is deterministic. Depth-first follows the same
//! successor order (the target first, table patches before objects, best placement first) and
//! returns the first goal it meets.

use super::PlanError;
use super::graph::{Counters, Edge, Node, Planner, Support};
use crate::grasp::ReachedGrasp;
use crate::robot::Joints;
use crate::robot::ik::wrap_to_pi;
use std::cmp::{Ordering, Reverse};
use std::collections::{BinaryHeap, HashSet};
use std::time::Instant;

/// Which search to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum SearchKind {
    /// Fewest steps, then fewest moves of other objects, then least motion (the default).
    BestFirst,
    /// The paper's depth-first search: the first plan found.
    DepthFirst,
}

impl SearchKind {
    /// Its name on the command line and in file names: `best-first` or `dfs`.
    pub fn name(self) -> &'static str {
        match self {
            SearchKind::BestFirst => "best-first",
            SearchKind::DepthFirst => "dfs",
        }
    }
}

impl std::str::FromStr for SearchKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "best-first" => Ok(SearchKind::BestFirst),
            "dfs" | "depth-first" => Ok(SearchKind::DepthFirst),
            other => Err(format!("unknown search `{other}`, expected best-first or dfs")),
        }
    }
}

/// A plan as the search found it: the edges from the start and the goal's target grasp.
#[derive(Clone, Debug)]
pub struct Found {
    /// The edges, in order.
    pub edges: Vec<Edge>,
    /// The node after each edge (the last is the goal).
    pub nodes: Vec<Node>,
    /// The target grasp as reached at the goal.
    pub target: ReachedGrasp,
    /// The plan's motion cost, rad.
    pub motion_cost: f64,
}

/// Why no plan was found.
#[derive(Clone, Debug, PartialEq, thiserror::Error, serde::Serialize)]
#[non_exhaustive]
pub enum NoPlan {
    /// No placement query gave a placement above the threshold (on the table: that also puts
    /// a resting face of the object's hull down, see `PlannerSettings::max_rest_tilt_deg`).
    #[error(
        "no stable placement found: {queries} placement queries, none scored above the threshold (on the table: with a face the object can rest on down)"
    )]
    NoStablePlacement {
        /// Queries run.
        queries: usize,
    },
    /// Placements exist, but no grasp is valid both where an object is and where it would go.
    #[error(
        "no common grasp: {placements} placements found, none reachable with a grasp valid at both ends ({checked} checked)"
    )]
    NoCommonGrasp {
        /// Placements accepted.
        placements: usize,
        /// Edges checked.
        checked: usize,
    },
    /// Arrangements were reached, but the target grasp is valid in none of them.
    #[error(
        "the target grasp is unreachable in every arrangement reached ({goal_tests} tried; rejections: {rejections})"
    )]
    TargetGraspUnreachable {
        /// Goal tests run.
        goal_tests: usize,
        /// The rejections, `kind: count`, comma-separated.
        rejections: String,
    },
    /// The node or time budget ran out first.
    #[error("search budget exhausted after {nodes} nodes and {seconds:.1} s")]
    Budget {
        /// Nodes expanded.
        nodes: usize,
        /// Time spent, s.
        seconds: f64,
    },
}

impl NoPlan {
    /// A short label of the reason, for counting failures by cause.
    pub fn label(&self) -> &'static str {
        match self {
            NoPlan::NoStablePlacement { .. } => "no plan: no stable placement",
            NoPlan::NoCommonGrasp { .. } => "no plan: no common grasp",
            NoPlan::TargetGraspUnreachable { .. } => "no plan: the target grasp unreachable",
            NoPlan::Budget { .. } => "no plan: the search budget ran out",
        }
    }
}

/// What a search did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SearchStats {
    /// Nodes expanded (goal-tested).
    pub nodes_expanded: usize,
    /// Nodes generated.
    pub nodes_generated: usize,
    /// Wall-clock time, s.
    pub seconds: f64,
    /// The graph's counters.
    pub counters: Counters,
}

/// Joint-space distance, each joint's difference wrapped to (−π, π], rad.
pub fn joint_distance(a: &Joints, b: &Joints) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| wrap_to_pi(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// One node of the search tree.
struct Visit {
    node: Node,
    parent: Option<(usize, Edge)>,
    steps: usize,
    others: usize,
    motion: f64,
    joints: Joints,
}

/// A queue entry's key: (steps, other moves, motion, insertion order), smallest first.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Key(usize, usize, f64, usize);

impl Eq for Key {}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        (self.0, self.1)
            .cmp(&(other.0, other.1))
            .then(self.2.total_cmp(&other.2))
            .then(self.3.cmp(&other.3))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Entry {
    Node(usize),
    Group {
        visit: usize,
        object: usize,
        support: SupportKey,
    },
}

/// [`Support`] with an order, for queue entries.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum SupportKey {
    Table(usize),
    Object(usize),
}

impl From<SupportKey> for Support {
    fn from(s: SupportKey) -> Support {
        match s {
            SupportKey::Table(i) => Support::Table(i),
            SupportKey::Object(j) => Support::Object(j),
        }
    }
}

/// The tree, the visited set, the budgets and the outcome of one search.
struct Run<'p, 'a> {
    planner: &'p Planner<'a>,
    visits: Vec<Visit>,
    seen: HashSet<Node>,
    started: Instant,
    expanded: usize,
    out_of_budget: bool,
}

impl<'p, 'a> Run<'p, 'a> {
    fn new(planner: &'p Planner<'a>) -> Self {
        let start = planner.start();
        let mut seen = HashSet::new();
        seen.insert(start.clone());
        Run {
            planner,
            visits: vec![Visit {
                node: start,
                parent: None,
                steps: 0,
                others: 0,
                motion: 0.0,
                joints: planner.start_joints(),
            }],
            seen,
            started: Instant::now(),
            expanded: 0,
            out_of_budget: false,
        }
    }

    /// Whether a budget ran out (and marks it).
    fn over_budget(&mut self) -> bool {
        let s = &self.planner.settings;
        if self.expanded >= s.max_nodes || self.started.elapsed().as_secs_f64() >= s.time_budget_s {
            self.out_of_budget = true;
        }
        self.out_of_budget
    }

    /// The (object, support) groups of visit `v`, in successor order: the target first; other
    /// objects only when the hand is free and moving them is allowed.
    fn groups(&self, v: usize) -> Vec<(usize, SupportKey)> {
        let p = self.planner;
        let visit = &self.visits[v];
        if visit.steps >= p.settings.max_steps {
            return Vec::new();
        }
        let target = p.problem.target;
        let mut objects = vec![target];
        if p.settings.move_others && !visit.node.in_hand {
            objects.extend((0..p.problem.objects.len()).filter(|&k| k != target));
        }
        let mut out = Vec::new();
        for k in objects {
            if !p.is_free(&visit.node, k) {
                continue;
            }
            for s in p.supports_for(&visit.node, k) {
                let key = match s {
                    Support::Table(i) => SupportKey::Table(i),
                    Support::Object(j) => SupportKey::Object(j),
                    Support::Hand => continue,
                };
                out.push((k, key));
            }
        }
        out
    }

    /// The children of visit `v` through group (`object`, `support`), added to the tree.
    fn children(&mut self, v: usize, object: usize, support: SupportKey) -> Result<Vec<usize>, PlanError> {
        let p = self.planner;
        let node = self.visits[v].node.clone();
        let mut out = Vec::new();
        for (edge, next) in p.edges(&node, object, support.into())? {
            if !self.seen.insert(next.clone()) {
                continue;
            }
            let parent = &self.visits[v];
            let from = edge.pick.map_or(parent.joints, |pick| pick.grasp_joints);
            let motion =
                parent.motion + joint_distance(&parent.joints, &from) + joint_distance(&from, &edge.place.grasp_joints);
            let visit = Visit {
                node: next,
                steps: parent.steps + 1,
                others: parent.others + usize::from(object != p.problem.target),
                motion,
                joints: edge.place.grasp_joints,
                parent: Some((v, edge)),
            };
            self.visits.push(visit);
            out.push(self.visits.len() - 1);
        }
        Ok(out)
    }

    /// Goal test of visit `v`.
    fn goal(&mut self, v: usize) -> Result<Option<ReachedGrasp>, PlanError> {
        self.expanded += 1;
        Ok(self.planner.goal(&self.visits[v].node)?.ok())
    }

    fn found(&self, v: usize, target: ReachedGrasp) -> Found {
        let mut edges = Vec::new();
        let mut nodes = Vec::new();
        let mut at = v;
        while let Some((parent, edge)) = &self.visits[at].parent {
            edges.push(edge.clone());
            nodes.push(self.visits[at].node.clone());
            at = *parent;
        }
        edges.reverse();
        nodes.reverse();
        Found {
            edges,
            nodes,
            target,
            motion_cost: self.visits[v].motion,
        }
    }

    fn failure(&self) -> NoPlan {
        let c = self.planner.counters.borrow();
        if self.out_of_budget {
            NoPlan::Budget {
                nodes: self.expanded,
                seconds: self.started.elapsed().as_secs_f64(),
            }
        } else if c.placements_accepted == 0 {
            NoPlan::NoStablePlacement {
                queries: c.placement_queries,
            }
        } else if c.edges_valid == 0 {
            NoPlan::NoCommonGrasp {
                placements: c.placements_accepted,
                checked: c.edges_checked,
            }
        } else {
            NoPlan::TargetGraspUnreachable {
                goal_tests: c.goal_tests,
                rejections: c
                    .goal_rejections
                    .iter()
                    .map(|(k, n)| format!("{k}: {n}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            }
        }
    }

    fn stats(&self) -> SearchStats {
        SearchStats {
            nodes_expanded: self.expanded,
            nodes_generated: self.visits.len(),
            seconds: self.started.elapsed().as_secs_f64(),
            counters: self.planner.counters.borrow().clone(),
        }
    }

    fn best_first(&mut self) -> Result<Option<Found>, PlanError> {
        let mut queue = BinaryHeap::new();
        let mut seq = 0usize;
        let mut push = |queue: &mut BinaryHeap<_>, key: (usize, usize, f64), entry: Entry| {
            queue.push(Reverse((Key(key.0, key.1, key.2, seq), entry)));
            seq += 1;
        };
        push(&mut queue, (0, 0, 0.0), Entry::Node(0));
        while let Some(Reverse((_, entry))) = queue.pop() {
            if self.over_budget() {
                return Ok(None);
            }
            match entry {
                Entry::Node(v) => {
                    if let Some(target) = self.goal(v)? {
                        return Ok(Some(self.found(v, target)));
                    }
                    let visit = &self.visits[v];
                    let (steps, others, motion) = (visit.steps, visit.others, visit.motion);
                    for (object, support) in self.groups(v) {
                        let other = usize::from(object != self.planner.problem.target);
                        push(
                            &mut queue,
                            (steps + 1, others + other, motion),
                            Entry::Group {
                                visit: v,
                                object,
                                support,
                            },
                        );
                    }
                }
                Entry::Group { visit, object, support } => {
                    for c in self.children(visit, object, support)? {
                        let child = &self.visits[c];
                        push(&mut queue, (child.steps, child.others, child.motion), Entry::Node(c));
                    }
                }
            }
        }
        Ok(None)
    }

    fn depth_first(&mut self, v: usize) -> Result<Option<Found>, PlanError> {
        if self.over_budget() {
            return Ok(None);
        }
        if let Some(target) = self.goal(v)? {
            return Ok(Some(self.found(v, target)));
        }
        for (object, support) in self.groups(v) {
            for c in self.children(v, object, support)? {
                if let Some(found) = self.depth_first(c)? {
                    return Ok(Some(found));
                }
                if self.out_of_budget {
                    return Ok(None);
                }
            }
        }
        Ok(None)
    }
}

/// Searches `planner`'s graph with `kind`: the plan found, or why there is none, and what the
/// search did. Errors are bad input met on the way (a cloud that gives no obstacle, a failing
/// placement query).
pub fn search(planner: &Planner<'_>, kind: SearchKind) -> Result<(Result<Found, NoPlan>, SearchStats), PlanError> {
    let mut run = Run::new(planner);
    let found = match kind {
        SearchKind::BestFirst => run.best_first()?,
        SearchKind::DepthFirst => run.depth_first(0)?,
    };
    let stats = run.stats();
    Ok((found.ok_or_else(|| run.failure()), stats))
}
