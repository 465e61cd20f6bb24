//! The planner's placement options shared by `regrasp plan` and `regrasp eval plan`.

use regrasp::planner::PlannerSettings;

/// How the planner's table queries are built (see `docs/planner.md`).
#[derive(clap::Args, Debug, Clone)]
pub struct PlacementFlags {
    /// Turned rests (hull faces scored by the classifier) added to each table query (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().turned_rests_per_support)]
    pub turned_rests: usize,
    /// Query every table patch with its own proposals instead of one query moved to each patch.
    #[arg(long)]
    pub query_every_patch: bool,
    /// Grasps synthesised where a resting object was observed, merged into its grasps (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().start_grasps_per_object)]
    pub start_grasps: usize,
    /// Grasps synthesised where a resting object was observed when none of its own picks it
    /// there (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().start_grasps_when_unpickable)]
    pub unpickable_grasps: usize,
    /// Headings at which a table query of an object observed resting on the table also offers
    /// that rest at the patch centre, and of an object observed in the hand, lowered as held
    /// when it would rest so (0: none, at most 4).
    #[arg(long, default_value_t = PlannerSettings::default().observed_rests)]
    pub observed_rests: usize,
    /// Keep a learned table placement of an object observed on the table only when it puts a
    /// resting face of the object's hull down to within this angle, deg (0: no check).
    #[arg(long, default_value_t = PlannerSettings::default().max_rest_tilt_deg)]
    pub max_rest_tilt: f64,
    /// Lean placements (stood steeply against another object, the lower end on the table) added
    /// to each query on an object (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().leans_per_support)]
    pub leans: usize,
    /// Physics trials each lean must survive on the planner's own hull estimates before it is
    /// offered (0: its statics alone).
    #[arg(long, default_value_t = PlannerSettings::default().lean_trials)]
    pub lean_trials: usize,
    /// Grasps chosen from above at both ends for a move that turns an object over, tried when
    /// none of its list makes the move (0: none).
    #[arg(long, default_value_t = PlannerSettings::default().turn_grasps)]
    pub turn_grasps: usize,
}
