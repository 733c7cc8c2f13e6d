//! Reading LIGGGHTS outputs into plain particle data for `demflow-measure`:
//! `dump custom` text dumps (spheres, and clumps grouped by
//! `id_multisphere`), `fix print` tables and the phase lines the settling
//! loops print.

use std::collections::BTreeMap;
use std::path::Path;

/// Why a LIGGGHTS output could not be read.
#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file's content is not what the backend wrote.
    #[error("{path}, line {line}: {message}")]
    Format {
        /// The file.
        path: String,
        /// 1-based line number (0: the file as a whole).
        line: usize,
        /// What was expected.
        message: String,
    },
}

/// One sphere of a dump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DumpSphere {
    /// Atom id.
    pub id: u64,
    /// Clump (`id_multisphere`) id; 0 or negative for a lone sphere.
    pub body: i64,
    /// Centre \[m\].
    pub position: [f64; 3],
    /// Velocity \[m/s\].
    pub velocity: [f64; 3],
    /// Radius \[m\].
    pub radius: f64,
    /// Mass \[kg\]: LIGGGHTS gives every sphere of a clump the whole clump's mass.
    pub mass: f64,
}

/// One clump reconstructed from its spheres.
#[derive(Debug, Clone, PartialEq)]
pub struct DumpBody {
    /// Clump id.
    pub id: i64,
    /// Centre of mass \[m\]: the sphere-volume-weighted mean of the sphere
    /// centres, exact for clumps whose spheres do not overlap (the
    /// campaign's clump: two touching spheres).
    pub com: [f64; 3],
    /// Clump mass \[kg\].
    pub mass: f64,
    /// Number of spheres found.
    pub spheres: usize,
}

/// A parsed `dump custom` snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct Dump {
    /// Timestep of the snapshot.
    pub step: u64,
    /// The spheres.
    pub spheres: Vec<DumpSphere>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> DumpError + '_ {
    move |source| DumpError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Dump {
    /// Reads the first snapshot of a text `dump custom` file that has at
    /// least the columns `id x y z radius` (`id_multisphere`, `vx vy vz` and
    /// `mass` are used when present).
    pub fn read(path: &Path) -> Result<Dump, DumpError> {
        let text = std::fs::read_to_string(path).map_err(io(path))?;
        Dump::parse(&text, &path.display().to_string())
    }

    /// Parses dump text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Dump, DumpError> {
        let err = |line: usize, message: String| DumpError::Format {
            path: origin.to_string(),
            line,
            message,
        };
        let lines: Vec<&str> = text.lines().collect();
        let find = |item: &str| lines.iter().position(|l| l.starts_with(item));
        let step_at = find("ITEM: TIMESTEP").ok_or_else(|| err(0, "no `ITEM: TIMESTEP`".into()))?;
        let step = lines
            .get(step_at + 1)
            .and_then(|l| l.trim().parse::<u64>().ok())
            .ok_or_else(|| err(step_at + 2, "expected the timestep".into()))?;
        let n_at = find("ITEM: NUMBER OF ATOMS")
            .ok_or_else(|| err(0, "no `ITEM: NUMBER OF ATOMS`".into()))?;
        let n = lines
            .get(n_at + 1)
            .and_then(|l| l.trim().parse::<usize>().ok())
            .ok_or_else(|| err(n_at + 2, "expected the atom count".into()))?;
        let a_at = find("ITEM: ATOMS").ok_or_else(|| err(0, "no `ITEM: ATOMS`".into()))?;
        let cols: Vec<&str> = lines[a_at]["ITEM: ATOMS".len()..]
            .split_whitespace()
            .collect();
        let col = |name: &str| cols.iter().position(|c| *c == name);
        let need = |name: &str| {
            col(name).ok_or_else(|| {
                err(
                    a_at + 1,
                    format!("no column `{name}` (columns: {})", cols.join(" ")),
                )
            })
        };
        let (ci, cx, cy, cz, cr) = (
            need("id")?,
            need("x")?,
            need("y")?,
            need("z")?,
            need("radius")?,
        );
        let (cb, cm) = (col("id_multisphere"), col("mass"));
        let cv = match (col("vx"), col("vy"), col("vz")) {
            (Some(a), Some(b), Some(c)) => Some([a, b, c]),
            _ => None,
        };
        let mut spheres = Vec::with_capacity(n);
        for k in 0..n {
            let ln = a_at + 1 + k;
            let line = lines
                .get(ln)
                .ok_or_else(|| err(ln + 1, format!("the dump ends after {k} of {n} atoms")))?;
            let v: Vec<&str> = line.split_whitespace().collect();
            if v.len() < cols.len() {
                return Err(err(
                    ln + 1,
                    format!("{} values, expected {}", v.len(), cols.len()),
                ));
            }
            let f = |i: usize| {
                v[i].parse::<f64>()
                    .map_err(|_| err(ln + 1, format!("`{}` ({}) is not a number", v[i], cols[i])))
            };
            let id = v[ci]
                .parse::<u64>()
                .map_err(|_| err(ln + 1, format!("`{}` is not an atom id", v[ci])))?;
            let body = match cb {
                Some(i) => f(i)? as i64,
                None => -1,
            };
            let velocity = match cv {
                Some([a, b, c]) => [f(a)?, f(b)?, f(c)?],
                None => [0.0; 3],
            };
            spheres.push(DumpSphere {
                id,
                body,
                position: [f(cx)?, f(cy)?, f(cz)?],
                velocity,
                radius: f(cr)?,
                mass: match cm {
                    Some(i) => f(i)?,
                    None => f64::NAN,
                },
            });
        }
        Ok(Dump { step, spheres })
    }

    /// Sphere centres and radii (for the heap measurements).
    pub fn sphere_arrays(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        (
            self.spheres.iter().map(|s| s.position).collect(),
            self.spheres.iter().map(|s| s.radius).collect(),
        )
    }

    /// The clumps, grouped by `id_multisphere`, sorted by id. A sphere
    /// without a body id (≤ 0) is its own body.
    pub fn bodies(&self) -> Vec<DumpBody> {
        let mut groups: BTreeMap<i64, Vec<&DumpSphere>> = BTreeMap::new();
        for s in &self.spheres {
            let key = if s.body > 0 { s.body } else { -(s.id as i64) };
            groups.entry(key).or_default().push(s);
        }
        groups
            .into_iter()
            .map(|(id, ss)| {
                let w: Vec<f64> = ss.iter().map(|s| s.radius.powi(3)).collect();
                let wsum: f64 = w.iter().sum();
                let mut com = [0.0; 3];
                for (s, wi) in ss.iter().zip(&w) {
                    for (c, x) in com.iter_mut().zip(s.position) {
                        *c += x * wi / wsum;
                    }
                }
                DumpBody {
                    id,
                    com,
                    mass: ss[0].mass,
                    spheres: ss.len(),
                }
            })
            .collect()
    }

    /// Clump centres of mass and masses (for the region measurements).
    pub fn body_arrays(&self) -> (Vec<[f64; 3]>, Vec<f64>) {
        self.bodies().into_iter().map(|b| (b.com, b.mass)).unzip()
    }
}

/// A numeric table written by `fix print` (`title` line, then rows of
/// comma- or space-separated numbers). Lines starting with `#` are skipped.
pub fn read_table(path: &Path) -> Result<Vec<Vec<f64>>, DumpError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut rows = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || t.starts_with(|c: char| c.is_ascii_alphabetic()) {
            continue;
        }
        let row: Result<Vec<f64>, _> = t
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|x| !x.is_empty())
            .map(str::parse::<f64>)
            .collect();
        rows.push(row.map_err(|_| DumpError::Format {
            path: path.display().to_string(),
            line: k + 1,
            message: format!("expected numbers, got `{t}`"),
        })?);
    }
    Ok(rows)
}

/// A settling phase as the script's `print` line reported it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhaseRecord {
    /// Phase label.
    pub phase: String,
    /// Whether it ended by the kinetic-energy criterion (not the time limit).
    pub settled: bool,
    /// Simulated time at its end \[s\].
    pub time: f64,
}

/// The `demflow-phase` lines of a LIGGGHTS log (the echoed `print` command
/// lines are skipped: they carry the unexpanded variable).
pub fn phases_from_log(log: &str) -> Vec<PhaseRecord> {
    log.lines()
        .filter_map(|l| {
            let rest = l.trim().strip_prefix("demflow-phase ")?;
            let v: Vec<&str> = rest.split_whitespace().collect();
            if v.len() != 3 {
                return None;
            }
            Some(PhaseRecord {
                phase: v[0].to_string(),
                settled: v[1] == "1",
                time: v[2].parse().ok()?,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const DUMP: &str = "ITEM: TIMESTEP\n20002\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS ff ff ff\n-0.05 0.05\n-0.05 0.05\n-0.01 0.1\nITEM: ATOMS id id_multisphere type x y z vx vy vz radius mass \n1 7 1 0 0 0.0015 0 0 0 0.0015 5.2927e-05\n2 7 1 0.002 0 0.0015 0 0 0 0.0005 5.2927e-05\n3 9 1 0.01 0.01 0.0015 0 0 0 0.0015 5.2927e-05\n4 9 1 0.01 0.012 0.0015 0 0 0 0.0005 5.2927e-05\n";

    #[test]
    fn clumps_are_grouped_with_their_volume_weighted_centre() {
        let d = Dump::parse(DUMP, "mem").unwrap();
        assert_eq!(d.step, 20002);
        let b = d.bodies();
        assert_eq!(b.len(), 2);
        // Volumes 27:1 → the COM lies 1/28 of the 2 mm from the big sphere.
        assert!((b[0].com[0] - 0.002 / 28.0).abs() < 1e-12, "{:?}", b[0]);
        assert!((b[1].com[1] - (0.01 + 0.002 / 28.0)).abs() < 1e-12);
        assert_eq!(b[0].spheres, 2);
        assert_eq!(b[0].mass, 5.2927e-05);
    }

    #[test]
    fn a_truncated_dump_names_the_line() {
        let cut: String = DUMP.lines().take(11).collect::<Vec<_>>().join("\n");
        let e = Dump::parse(&cut, "x.dump").unwrap_err().to_string();
        assert!(e.contains("x.dump") && e.contains("2 of 4"), "{e}");
    }

    #[test]
    fn phase_lines_skip_the_echoed_command() {
        let log = "print \"demflow-phase fill 1 ${simtime}\"\ndemflow-phase fill 1 0.25\n";
        let p = phases_from_log(log);
        assert_eq!(
            p,
            vec![PhaseRecord {
                phase: "fill".into(),
                settled: true,
                time: 0.25
            }]
        );
    }
}
