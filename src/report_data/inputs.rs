//! What the report is collected from: the campaign, its expansion and a
//! plan of every node (its own file so the sections read it without
//! depending on the collector).

use demflow_core::{NodeId, Plan};
use demflow_engine_api::Engine;

use crate::campaign::Campaign;
use crate::expand::Expanded;

/// What [`collect`] needs besides the plan.
pub struct ReportInputs<'a> {
    /// The loaded campaign.
    pub campaign: &'a Campaign,
    /// The engine whose results are shown (`--engine`, else the campaign's).
    pub engine: &'a dyn Engine,
    /// The expanded campaign (node side table).
    pub expanded: &'a Expanded,
    /// A plan of every node (see [`crate::expand::select_targets`] with no
    /// targets); its outputs are what the report shows.
    pub plan: &'a Plan,
    /// The command that computes what is missing, printed in the report.
    pub run_command: Option<String>,
    /// The generation time as it should be printed (passed in so the same
    /// cache renders the same bytes).
    pub generated_at: Option<String>,
    /// Cheap nodes whose evaluation failed while planning, with the error
    /// (see [`plan_all`]); shown as failed.
    pub failed: &'a [(NodeId, String)],
}
