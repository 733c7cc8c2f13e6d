//! `demflow report`: the HTML report of a campaign's cached results.

use std::path::Path;
use std::process::ExitCode;

use miette::{Result, miette};

use super::loaded::{load, plan_everything};

/// `demflow report`: plan everything (cheap nodes evaluate in memory, no
/// simulation runs), map the outputs into the report and write DIR/index.html.
pub fn report(
    path: &Path,
    out_dir: &Path,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let (plan, failed) = plan_everything(&l, cache_dir)?;
    let mut run_command = format!("demflow run {}", path.display());
    if let Some(e) = engine {
        run_command.push_str(&format!(" --engine {e}"));
    }
    run_command.push_str(&format!(" --cache {}", cache_dir.display()));
    let inputs = demflow::report_data::ReportInputs {
        campaign: &l.campaign,
        engine: l.engine.as_ref(),
        expanded: &l.expanded,
        plan: &plan,
        run_command: Some(run_command),
        generated_at: None,
        failed: &failed,
    };
    let data = demflow::report_data::collect(&inputs);
    let file = demflow_report::write_html(out_dir, &data).map_err(|e| miette!("{e}"))?;
    for m in &data.missing {
        eprintln!("not computed yet: {}: {}", m.stage, m.reason);
    }
    for w in &data.warnings {
        eprintln!("warning: {w}");
    }
    println!("{}", file.display());
    Ok(ExitCode::SUCCESS)
}
