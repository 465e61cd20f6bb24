//! The learned method's options shared by `regrasp place` and `regrasp eval placement`: the
//! overlap check, the oversampling pool and the CEM score (see `docs/placement.md`).

use regrasp::placement::PlacementError;
use regrasp::placement::cem::{CemSettings, RefinedScore};
use regrasp::placement::learned::{LearnedPlacer, Oversampling};

/// How the learned method builds and filters its placements beyond the paper's method.
#[derive(clap::Args, Debug, Clone)]
pub struct LearnedFlags {
    /// Proposals drawn per placement asked; the pool is scored once and the placements returned
    /// are chosen distinct first (1 with `--pool-turns 1`: the paper's method).
    #[arg(long, default_value_t = Oversampling::DIVERSE.proposals)]
    pub pool_proposals: usize,
    /// Copies of each proposal turned about the support's vertical centre line, the proposal
    /// included (1: none).
    #[arg(long, default_value_t = Oversampling::DIVERSE.turns)]
    pub pool_turns: usize,
    /// Copies of each (turned) proposal moved 4 cm sideways, in this many directions evenly
    /// round (0: none).
    #[arg(long, default_value_t = Oversampling::DIVERSE.shifts)]
    pub pool_shifts: usize,
    /// Score placements by the classifier alone, without the check that rejects placements
    /// cutting through the support's cloud (the paper's method).
    #[arg(long)]
    pub no_overlap_check: bool,
    /// A refined placement's score: `mean` of every classifier value CEM saw for it (robust to
    /// the classifier's noise), or the `best` one (the paper's).
    #[arg(long, default_value_t = RefinedScore::default())]
    pub cem_score: RefinedScore,
    /// Refine by CEM only the proposals whose unrefined score is at least this (0: all, the
    /// paper's); the others keep their pose and score and cost no classifier calls.
    #[arg(long, default_value_t = CemSettings::default().refine_above)]
    pub cem_refine_above: f64,
}

impl LearnedFlags {
    /// The placer with these options; a pool of 0 is an error naming the flag.
    pub fn apply(&self, placer: LearnedPlacer) -> Result<LearnedPlacer, PlacementError> {
        let cem = CemSettings {
            score: self.cem_score,
            refine_above: self.cem_refine_above,
            ..*placer.cem()
        };
        let placer = placer.with_cem(cem)?;
        let placer = if self.no_overlap_check {
            placer.with_overlap(None)
        } else {
            placer
        };
        placer.with_oversampling(Oversampling {
            proposals: self.pool_proposals,
            turns: self.pool_turns,
            shifts: self.pool_shifts,
        })
    }
}
