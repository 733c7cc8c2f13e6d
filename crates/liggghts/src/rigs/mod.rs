//! The rigs as LIGGGHTS runs: each function writes the meshes and the input
//! script of the embedded rig's procedure (`demflow-rigs`), runs it, reads
//! the outputs and measures them with `demflow-measure`.
//!
//! Where LIGGGHTS cannot do literally what the embedded engine does, the
//! script does the nearest equivalent, noted at the spot:
//! - fallen clumps: the box floor lies where the embedded engine removes
//!   them (`kill_below`); atoms leaving a fixed boundary are deleted, and
//!   `fix multisphere` deletes their clump;
//! - scraping by deletion (fills): LIGGGHTS cannot select clumps by their
//!   centre of mass, so a fill runs in two invocations: settle and write a
//!   restart and a dump; the backend picks the clumps whose centre of mass
//!   lies above the rim from the dump, and the second invocation deletes
//!   their atoms by id (`delete_atoms group`) and settles;
//! - the double-cell and silo fills level the same way (two invocations);
//!   opening a gate is restarting without its mesh; the silo's mass record
//!   comes from a dump per sampling interval (see [`bins`]);
//! - the chute's walls reach below the shared silo fill's box: the run
//!   widens it with `change_box` after a `run 0`.

pub mod bins;
mod ctx;
mod fills;
mod inclined_plane;
mod pipe;
pub mod procedure;
mod segment;
mod wall_shear;

pub use bins::{chute_geometry, double_cell_meshes, silo_meshes};
pub use segment::run_segment;

use std::path::Path;

use demflow_engine_api::{
    EngineError, FillRequest, MaterialState, ProgressSink, SimOutput, SimRequest,
};
use demflow_rigs::{Params, Settings};

use crate::run::Launcher;
use demflow_engine_api::SimStats;

use ctx::{Ctx, failed};
use fills::{FillKind, column_fill};
use inclined_plane::inclined_plane;
use pipe::pipe;
use wall_shear::wall_shear;

/// Rigs this backend runs.
pub const SUPPORTED_RIGS: [&str; 8] = [
    "inclined_plane",
    "bulk_density",
    "wall_shear",
    "full_pipe",
    "split_pipe",
    "double_cell",
    "silo",
    "chute",
];

/// Parameters a fill depends on (the embedded engine's rule).
fn fill_parameters(
    fixed: &std::collections::BTreeMap<String, f64>,
    state: MaterialState,
) -> Vec<String> {
    demflow_rigs::common::all_parameters(state)
        .into_iter()
        .filter(|p| !fixed.contains_key(p))
        .collect()
}

/// Computes a fill state (`pipe_fill`, `ring_fill`).
pub fn run_fill(
    launcher: &Launcher,
    request: &FillRequest,
    out_dir: &Path,
    progress: &dyn ProgressSink,
) -> Result<SimStats, EngineError> {
    let name = request.fill.name.as_str();
    let rig = match name {
        "pipe_fill" => "split_pipe",
        "ring_fill" => "wall_shear",
        "double_cell_fill" => "double_cell",
        "silo_fill" => "silo",
        other => {
            return Err(failed(
                other,
                "the liggghts engine computes the fills pipe_fill, ring_fill, double_cell_fill and silo_fill only",
            ));
        }
    };
    let settings = Settings::resolve(rig, &request.fill.settings)?;
    let fixed = settings.params("fill_params");
    let used = fill_parameters(&fixed, request.material_state);
    let params = Params::from_set(&request.params, &used, request.material_state)?.with(&fixed)?;
    let ctx = Ctx::new(
        name,
        settings,
        params,
        request.material_state,
        &request.particle,
        request.seed,
        launcher,
        out_dir,
        progress,
    )?;
    match name {
        "pipe_fill" => column_fill(&ctx, FillKind::Pipe),
        "double_cell_fill" => bins::double_cell_fill(&ctx),
        "silo_fill" => bins::silo_fill(&ctx),
        _ => column_fill(&ctx, FillKind::Ring),
    }?;
    Ok(ctx.take_stats())
}

/// Runs one rig.
pub fn run(
    launcher: &Launcher,
    request: &SimRequest,
    fill_dir: Option<&Path>,
    out_dir: &Path,
    progress: &dyn ProgressSink,
) -> Result<SimOutput, EngineError> {
    let rig = request.rig.as_str();
    let settings = Settings::resolve(rig, &request.settings)?;
    let used = demflow_engine_api::Engine::parameters_used(
        &demflow_rigs::EmbeddedEngine::new(),
        rig,
        request.material_state,
    );
    let ctx = Ctx::of_request(request, settings, &used, launcher, out_dir, progress)?;
    let need_fill = || {
        fill_dir.ok_or_else(|| {
            failed(
                rig,
                "this rig starts from a fill state (fill_for) but none was given",
            )
        })
    };
    let mut out = match rig {
        "inclined_plane" => inclined_plane(&ctx),
        "split_pipe" => pipe(&ctx, need_fill()?, false),
        "full_pipe" => pipe(&ctx, need_fill()?, true),
        "wall_shear" => wall_shear(&ctx, need_fill()?),
        "double_cell" => bins::double_cell(&ctx, need_fill()?),
        "silo" => bins::silo(&ctx, need_fill()?, false),
        "chute" => bins::silo(&ctx, need_fill()?, true),
        other => Err(EngineError::UnknownRig {
            engine: "liggghts".into(),
            rig: other.into(),
            known: SUPPORTED_RIGS.join(", "),
        }),
    }?;
    // A rig that ran on a modified copy of the context returned that
    // copy's work in its output; add this context's.
    out.stats.add(&ctx.take_stats());
    Ok(out)
}
