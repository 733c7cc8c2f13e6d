//! The output files and details every rig writes.

use std::io::Write;
use std::path::Path;

use demflow_engine_api::EngineError;
use serde_json::{Value, json};

use crate::settings::Settings;

use super::errors::{dem_err, io_err};
use super::runner::Runner;
use super::scene::Scene;

/// Writes a CSV with a header and rows.
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<f64>]) -> Result<(), EngineError> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
    writeln!(f, "{}", header.join(",")).map_err(io_err(path))?;
    for r in rows {
        let line: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
        writeln!(f, "{}", line.join(",")).map_err(io_err(path))?;
    }
    f.flush().map_err(io_err(path))
}

/// The final particle snapshot and the rig meshes; returns the file names.
pub fn write_final(
    rig: &str,
    scene: &Scene,
    out_dir: &Path,
    extra_meshes: &[(&str, demflow_dem::TriMesh)],
) -> Result<Vec<String>, EngineError> {
    let mut files = Vec::new();
    let vtk = out_dir.join("particles_final.vtk");
    demflow_dem::write_vtk_particles(&vtk, &scene.world).map_err(dem_err(rig))?;
    files.push("particles_final.vtk".to_string());
    for p in demflow_dem::output::write_wall_meshes(out_dir, "mesh", &scene.world)
        .map_err(dem_err(rig))?
    {
        if let Some(n) = p.file_name().and_then(|n| n.to_str()) {
            files.push(n.to_string());
        }
    }
    for (name, m) in extra_meshes {
        let file = format!("mesh_{name}.stl");
        demflow_dem::mesh::write_stl(&out_dir.join(&file), m, name).map_err(dem_err(rig))?;
        files.push(file);
    }
    Ok(files)
}

/// Details every rig reports: timestep, counts, phases, warnings.
pub fn base_details(scene: &Scene, runner: &Runner, settings: &Settings) -> Value {
    json!({
        "dt": scene.dt,
        "rayleigh_time": scene.rayleigh,
        "dt_over_rayleigh": scene.dt / scene.rayleigh,
        "clump_mass": scene.clump_mass,
        "clump_length": scene.clump_length,
        "clumps": scene.world.body_count(),
        "simulated_time": scene.world.time(),
        "steps": scene.world.step_count(),
        "phases": runner.phases,
        "warnings": runner.warnings,
        "settled": runner.warnings.is_empty(),
        "settings": settings.to_json(),
    })
}
