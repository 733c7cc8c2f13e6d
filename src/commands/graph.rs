//! `demflow graph`: the build graph as DOT or Mermaid.

use std::path::Path;
use std::process::ExitCode;

use miette::Result;

use super::loaded::load;
use crate::cli::GraphFormat;

pub fn graph(path: &Path, format: GraphFormat, engine: Option<&str>) -> Result<ExitCode> {
    let l = load(path, engine)?;
    let text = match format {
        GraphFormat::Dot => l.graph.to_dot(),
        GraphFormat::Mermaid => l.graph.to_mermaid(),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}
