//! `demflow gc` and `demflow cache verify`: the cache's housekeeping.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use demflow_core::Cache;
use miette::{IntoDiagnostic, Result, miette};
use serde_json::json;

use super::loaded::{do_plan, load, open_cache};

pub fn gc(
    paths: &[PathBuf],
    dry_run: bool,
    engine: Option<&str>,
    cache_dir: &Path,
) -> Result<ExitCode> {
    let cache = if dry_run {
        Cache::at(cache_dir)
    } else {
        open_cache(cache_dir)?
    };
    let mut live = HashSet::new();
    for p in paths {
        let l = load(p, engine)?;
        let plan = do_plan(&l, &cache, &[])?;
        live.extend(plan.live_keys());
    }
    let report = cache.gc(&live, dry_run).map_err(|e| miette!("{e}"))?;
    for e in &report.removed {
        println!(
            "{} {} {:<40} {:>10} bytes",
            if dry_run { "would remove" } else { "removed" },
            e.key.short(),
            e.node_id.as_deref().unwrap_or("?"),
            e.bytes
        );
    }
    for e in &report.work_areas {
        println!(
            "{} {} {:<40} {:>10} bytes",
            if dry_run { "would remove" } else { "removed" },
            e.key.short(),
            "(checkpoints of an unfinished run)",
            e.bytes
        );
    }
    println!(
        "{} {} entries and {} work areas ({} bytes); kept {}",
        if dry_run { "would remove" } else { "removed" },
        report.removed.len(),
        report.work_areas.len(),
        report.bytes,
        report.kept
    );
    Ok(ExitCode::SUCCESS)
}

/// `demflow cache verify [--repair]`: see [`demflow_core::fsck`].
pub fn cache_verify(cache_dir: &Path, repair: bool, as_json: bool) -> Result<ExitCode> {
    if !cache_dir.is_dir() {
        return Err(miette!("cache {}: no such directory", cache_dir.display()));
    }
    let (report, moved) = if repair {
        let cache = open_cache(cache_dir)?;
        let lock = cache
            .lock_exclusive(false, |_| {})
            .map_err(|e| miette!("cache verify --repair: {e}"))?;
        let (report, moved) = cache.repair(&lock).map_err(|e| miette!("{e}"))?;
        (report, Some(moved))
    } else {
        let report = Cache::at(cache_dir).verify().map_err(|e| miette!("{e}"))?;
        (report, None)
    };
    // After a repair every finding has been moved out of the way.
    let clean = report.is_clean() || moved.is_some();
    if as_json {
        let out = json!({
            "cache": cache_dir,
            "report": report,
            "repaired": moved,
            "clean": clean,
        });
        println!("{}", serde_json::to_string_pretty(&out).into_diagnostic()?);
    } else {
        for (i, f) in report.findings.iter().enumerate() {
            let mut line = format!("{:<8}  {}", f.kind.word(), f.corruption);
            if let Some(m) = &moved {
                match &m[i] {
                    Some(q) => line.push_str(&format!(" → quarantined in {}", q.display())),
                    None => line.push_str(" (gone meanwhile)"),
                }
            }
            println!("{line}");
        }
        println!(
            "{} entries and {} manifests verified{}; {} problem(s){}{}",
            report.entries_ok,
            report.manifests_ok,
            if report.legacy_manifests > 0 {
                format!(
                    " ({} format-1 manifests without a hash, rewritten by the next run)",
                    report.legacy_manifests
                )
            } else {
                String::new()
            },
            report.findings.len(),
            if moved.is_some() && !report.is_clean() {
                ", all quarantined"
            } else {
                ""
            },
            if report.in_progress > 0 {
                format!(
                    "; {} in-progress item(s) in tmp/ left alone",
                    report.in_progress
                )
            } else {
                String::new()
            }
        );
    }
    Ok(if clean {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
