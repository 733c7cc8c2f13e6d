//! A campaign loaded for a command: parsed, expanded, its graph built, its engine ready.

use std::path::Path;

use demflow::campaign::{self, Campaign, CampaignError};
use demflow::engines::make_engine_with_rigs;
use demflow::eval::DemflowEvaluator;
use demflow::expand::{Expanded, expand, select_targets};
use demflow_core::{Cache, Graph, Plan};
use demflow_engine_api::Engine;
use miette::{Result, miette};

pub(super) struct Loaded {
    pub(super) campaign: Campaign,
    pub(super) engine: Box<dyn Engine>,
    pub(super) expanded: Expanded,
    pub(super) graph: Graph,
}

pub(super) fn campaign_error(e: CampaignError) -> miette::Report {
    match e {
        CampaignError::Yaml {
            file,
            line,
            column,
            message,
            report,
        } => {
            miette!("{file}:{line}:{column}: invalid campaign file: {message}\n{report}")
        }
        other => miette!("{other}"),
    }
}

pub(super) fn load(path: &Path, engine_override: Option<&str>) -> Result<Loaded> {
    let campaign = campaign::load(path).map_err(campaign_error)?;
    // A campaign's own engine spec is relative to the campaign file, a
    // command-line one to the current directory.
    let rig_files: Vec<_> = campaign.rig_files.values().cloned().collect();
    let engine = match engine_override {
        Some(spec) => make_engine_with_rigs(spec, Path::new("."), &rig_files),
        None => make_engine_with_rigs(&campaign.engine, &campaign.dir, &rig_files),
    }
    .map_err(|e| miette!("{e}"))?;
    engine.check_available().map_err(|e| miette!("{e}"))?;
    let expanded = expand(&campaign, engine.as_ref()).map_err(campaign_error)?;
    let graph =
        Graph::new(expanded.nodes.clone()).map_err(|e| miette!("{}: {e}", path.display()))?;
    Ok(Loaded {
        campaign,
        engine,
        expanded,
        graph,
    })
}

/// The cache of a command that writes (`run`, `gc`, `cache verify --repair`).
pub(super) fn open_cache(dir: &Path) -> Result<Cache> {
    Cache::open(dir).map_err(|e| miette!("cache {}: {e}", dir.display()))
}

pub(super) fn targets_of(l: &Loaded, targets: &[String]) -> Result<Vec<String>> {
    select_targets(&l.campaign, &l.expanded.nodes, targets).map_err(|e| miette!("{e}"))
}

pub(super) fn do_plan(l: &Loaded, cache: &Cache, targets: &[String]) -> Result<Plan> {
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    demflow_core::plan(&l.graph, &ev, cache, targets, &l.campaign.name).map_err(|e| miette!("{e}"))
}

/// The whole graph planned on `cache_dir`, for the commands that read
/// every result (`report`, `export`): nodes whose in-memory evaluation
/// fails are left out with their reason (`report_data::plan_all`); a
/// damaged cache entry is warned about, never trusted.
pub(super) fn plan_everything(
    l: &Loaded,
    cache_dir: &Path,
) -> Result<(Plan, Vec<(demflow_core::NodeId, String)>)> {
    let cache = Cache::at(cache_dir);
    let ev = DemflowEvaluator::new(&l.campaign, l.engine.as_ref(), &l.expanded);
    let (plan, failed) = demflow::report_data::plan_all(&l.graph, &ev, &cache, &l.campaign.name)
        .map_err(|e| miette!("{e}"))?;
    crate::warnings::warn_corrupt(&plan);
    Ok((plan, failed))
}
