//! `demflow export`: the cached results as CSV or JSON (`demflow::export`).

use std::path::Path;
use std::process::ExitCode;

use miette::{Result, miette};

use super::loaded::{load, plan_everything};
use crate::cli::ExportFormat;

/// Plans every node (cheap nodes evaluate in memory, no simulation runs),
/// collects the records and writes them to `output` or standard output.
pub fn export(
    path: &Path,
    targets: &[String],
    format: ExportFormat,
    output: Option<&Path>,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let (plan, failed) = plan_everything(&l, cache_dir)?;
    for (id, e) in &failed {
        eprintln!(
            "warning: `{id}` could not be evaluated, so it and what depends on it are not exported: {e}"
        );
    }
    let unknown: Vec<&String> = targets
        .iter()
        .filter(|t| {
            !plan.nodes.iter().any(|n| {
                n.id == **t || n.id.starts_with(&format!("{t}/")) || n.stage.as_deref() == Some(t)
            })
        })
        .collect();
    if !unknown.is_empty() {
        return Err(miette!(
            "no node or stage {}: give node ids (`sim/friction/full_pipe/p1`), id prefixes (`sim/friction`) or stage names (`verification`); `demflow plan {}` lists them",
            unknown
                .iter()
                .map(|t| format!("`{t}`"))
                .collect::<Vec<_>>()
                .join(", "),
            path.display()
        ));
    }
    let records = demflow::export::collect(&l.campaign, &l.expanded, &plan, targets)
        .map_err(|e| miette!("{e}"))?;
    let mut buf = Vec::new();
    match format {
        ExportFormat::Csv => {
            for w in demflow::export::write_csv(&records, &mut buf).map_err(|e| miette!("{e}"))? {
                eprintln!("warning: {w}");
            }
        }
        ExportFormat::Json => {
            serde_json::to_writer_pretty(&mut buf, &records).map_err(|e| miette!("{e}"))?;
            buf.push(b'\n');
        }
    }
    match output {
        Some(p) => std::fs::write(p, &buf).map_err(|e| miette!("writing {}: {e}", p.display()))?,
        None => {
            use std::io::Write;
            std::io::stdout()
                .write_all(&buf)
                .map_err(|e| miette!("writing standard output: {e}"))?
        }
    }
    eprintln!(
        "exported {} simulations and {} fits of {}",
        records.simulations.len(),
        records.fits.len(),
        l.campaign.name
    );
    Ok(ExitCode::SUCCESS)
}
