//! Output: particles as legacy VTK (ParaView opens it), meshes as STL, and a
//! CSV of per-step scalars.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::DemError;
use crate::mesh::write_stl;
use crate::wall::WallId;
use crate::world::World;

/// Writes every sphere as a point of a legacy-VTK POLYDATA file with its
/// radius, body id and velocity (in ParaView: Glyph filter, scale by radius).
pub fn write_vtk_particles(path: &Path, world: &World) -> Result<(), DemError> {
    let f = File::create(path).map_err(|e| DemError::io(path, e))?;
    let mut w = BufWriter::new(f);
    let io = |e| DemError::io(path, e);
    let n = world.sphere_count();
    writeln!(
        w,
        "# vtk DataFile Version 3.0\ndemflow-dem particles t={:e}\nASCII\nDATASET POLYDATA",
        world.time()
    )
    .map_err(io)?;
    writeln!(w, "POINTS {n} double").map_err(io)?;
    for s in world.spheres() {
        writeln!(
            w,
            "{:e} {:e} {:e}",
            s.position.x, s.position.y, s.position.z
        )
        .map_err(io)?;
    }
    writeln!(w, "VERTICES {n} {}", 2 * n).map_err(io)?;
    for k in 0..n {
        writeln!(w, "1 {k}").map_err(io)?;
    }
    writeln!(
        w,
        "POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default"
    )
    .map_err(io)?;
    for s in world.spheres() {
        writeln!(w, "{:e}", s.radius).map_err(io)?;
    }
    writeln!(w, "SCALARS body_id double 1\nLOOKUP_TABLE default").map_err(io)?;
    for s in world.spheres() {
        writeln!(w, "{}", s.body.0).map_err(io)?;
    }
    writeln!(w, "VECTORS velocity double").map_err(io)?;
    for s in world.spheres() {
        writeln!(
            w,
            "{:e} {:e} {:e}",
            s.velocity.x, s.velocity.y, s.velocity.z
        )
        .map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Writes every live mesh wall in its current position as `<prefix>_<wall name>.stl`.
pub fn write_wall_meshes(
    dir: &Path,
    prefix: &str,
    world: &World,
) -> Result<Vec<PathBuf>, DemError> {
    let mut out = Vec::new();
    for id in world.live_walls() {
        if let Some(m) = world.wall_mesh(id) {
            let name = world.wall_name(id).unwrap_or("wall");
            let safe: String = name
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let p = dir.join(format!("{prefix}_{safe}.stl"));
            write_stl(&p, &m, name)?;
            out.push(p);
        }
    }
    Ok(out)
}

/// Writes output every N steps on request: particle VTK, wall STL, and a CSV
/// of scalars (time, kinetic energy, and force x,y,z of each wall given).
/// Call [`Recorder::record`] from a run callback (or after every step).
pub struct Recorder {
    dir: PathBuf,
    vtk_every: Option<u64>,
    stl_every: Option<u64>,
    csv_every: Option<u64>,
    walls: Vec<WallId>,
    csv: Option<BufWriter<File>>,
    csv_path: PathBuf,
}

impl Recorder {
    /// A recorder writing into `dir` (created if missing). `None` disables an output.
    pub fn new(
        dir: &Path,
        vtk_every: Option<u64>,
        stl_every: Option<u64>,
        csv_every: Option<u64>,
        walls: Vec<WallId>,
    ) -> Result<Recorder, DemError> {
        std::fs::create_dir_all(dir).map_err(|e| DemError::io(dir, e))?;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            vtk_every,
            stl_every,
            csv_every,
            walls,
            csv: None,
            csv_path: dir.join("scalars.csv"),
        })
    }

    /// Writes whatever is due at the world's current step.
    pub fn record(&mut self, world: &World) -> Result<(), DemError> {
        let step = world.step_count();
        let due = |e: Option<u64>| e.is_some_and(|e| e > 0 && step.is_multiple_of(e));
        if due(self.vtk_every) {
            write_vtk_particles(&self.dir.join(format!("particles_{step:09}.vtk")), world)?;
        }
        if due(self.stl_every) {
            write_wall_meshes(&self.dir, &format!("mesh_{step:09}"), world)?;
        }
        if due(self.csv_every) {
            let path = self.csv_path.clone();
            let io = |e| DemError::io(&path, e);
            if self.csv.is_none() {
                let mut w = BufWriter::new(File::create(&path).map_err(io)?);
                write!(w, "step,time,kinetic_energy").map_err(io)?;
                for id in &self.walls {
                    let n = world.wall_name(*id).unwrap_or("wall");
                    write!(w, ",{n}_fx,{n}_fy,{n}_fz").map_err(io)?;
                }
                writeln!(w).map_err(io)?;
                self.csv = Some(w);
            }
            let w = self.csv.as_mut().expect("opened above");
            write!(w, "{step},{:e},{:e}", world.time(), world.kinetic_energy()).map_err(io)?;
            for id in &self.walls {
                let f = world.wall_load(*id).map(|l| l.force).unwrap_or_default();
                write!(w, ",{:e},{:e},{:e}", f.x, f.y, f.z).map_err(io)?;
            }
            writeln!(w).map_err(io)?;
        }
        Ok(())
    }

    /// Flushes the CSV.
    pub fn finish(&mut self) -> Result<(), DemError> {
        if let Some(w) = self.csv.as_mut() {
            w.flush().map_err(|e| DemError::io(&self.csv_path, e))?;
        }
        Ok(())
    }
}
