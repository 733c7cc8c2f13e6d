//! Reading back what the rigs write: VTK particle snapshots (the format of
//! [`crate::output::write_vtk_particles`]) and numeric CSV series. Beside
//! the writers so the formats cannot drift apart; outside the results code
//! hash (`crates/rigs/build.rs`), because reading decides no simulation's
//! result, so a reader fix does not invalidate every cached simulation.

use std::path::{Path, PathBuf};

/// A result file that could not be read back or is not what demflow writes.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// I/O error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The content is not what the writer produces.
    #[error("{file}: line {line}: {message}")]
    Format {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong and what is expected.
        message: String,
    },
}

/// Reads the named columns of a numeric CSV with a header line (as the
/// rigs write their series); one row per data line, values in the order
/// asked for. A missing column is an error unless it is in `optional` (then
/// NaN); a missing or non-numeric cell is an error naming its line.
pub fn read_csv_columns(
    path: &Path,
    columns: &[&str],
    optional: &[&str],
) -> Result<Vec<Vec<f64>>, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut lines = text.lines().enumerate();
    let header: Vec<&str> = lines
        .next()
        .map(|(_, l)| l.split(',').map(str::trim).collect())
        .unwrap_or_default();
    let mut idx = Vec::new();
    for c in columns {
        match header.iter().position(|h| h == c) {
            Some(i) => idx.push(Some(i)),
            // An optional column the file lacks reads as NaN (the silo
            // rig writes no chute mass column when it has no chute).
            None if optional.contains(c) => idx.push(None),
            None => {
                return Err(ReadError::Format {
                    file: path.to_path_buf(),
                    line: 1,
                    message: format!(
                        "no column `{c}` in the header (expected {}; found {})",
                        columns.join(", "),
                        header.join(", ")
                    ),
                });
            }
        }
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let mut row = Vec::with_capacity(idx.len());
        for (c, ix) in columns.iter().zip(&idx) {
            let Some(ix) = ix else {
                row.push(f64::NAN);
                continue;
            };
            let v = cells
                .get(*ix)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| ReadError::Format {
                    file: path.to_path_buf(),
                    line: i + 1,
                    message: format!("column `{c}`: expected a number"),
                })?;
            row.push(v);
        }
        rows.push(row);
    }
    Ok(rows)
}

/// Reads sphere centres (m) and radii (m) from a legacy-VTK particle file
/// as demflow-dem writes it (`POINTS n double`, then `SCALARS radius`).
pub fn read_vtk_spheres(path: &Path) -> Result<(Vec<[f64; 3]>, Vec<f64>), ReadError> {
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let fmt = |line: usize, message: String| ReadError::Format {
        file: path.to_path_buf(),
        line,
        message,
    };
    let lines: Vec<&str> = text.lines().collect();
    let count = |l: &str, what: &str, i: usize| -> Result<usize, ReadError> {
        l.split_whitespace()
            .nth(1)
            .and_then(|n| n.parse().ok())
            .ok_or_else(|| fmt(i + 1, format!("expected `{what} <count> ...`")))
    };
    let p = lines
        .iter()
        .position(|l| l.starts_with("POINTS"))
        .ok_or_else(|| {
            fmt(
                1,
                "no POINTS section (expected a demflow-dem particle file)".into(),
            )
        })?;
    let n = count(lines[p], "POINTS", p)?;
    let mut pos = Vec::with_capacity(n);
    for i in p + 1..p + 1 + n {
        let l = lines.get(i).ok_or_else(|| {
            fmt(
                i + 1,
                format!("file ends after {} of {n} points", pos.len()),
            )
        })?;
        let v: Vec<f64> = l
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        if v.len() != 3 {
            return Err(fmt(i + 1, "expected three coordinates x y z".into()));
        }
        pos.push([v[0], v[1], v[2]]);
    }
    let r = lines
        .iter()
        .position(|l| l.starts_with("SCALARS radius"))
        .ok_or_else(|| fmt(p + 1, "no `SCALARS radius` section".into()))?;
    // `SCALARS radius double 1`, then `LOOKUP_TABLE default`, then values.
    let start = r
        + 1
        + usize::from(
            lines
                .get(r + 1)
                .is_some_and(|l| l.starts_with("LOOKUP_TABLE")),
        );
    let mut radii = Vec::with_capacity(n);
    for i in start..start + n {
        let v = lines
            .get(i)
            .and_then(|l| l.trim().parse::<f64>().ok())
            .ok_or_else(|| fmt(i + 1, format!("expected radius {} of {n}", radii.len() + 1)))?;
        radii.push(v);
    }
    Ok((pos, radii))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtk_reader_reads_what_demflow_dem_writes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("particles_final.vtk");
        std::fs::write(
            &p,
            "# vtk DataFile Version 3.0\ndemflow-dem particles t=1e0\nASCII\nDATASET POLYDATA\n\
             POINTS 2 double\n1e-3 2e-3 3e-3\n-4e-3 0e0 5e-3\nVERTICES 2 4\n1 0\n1 1\n\
             POINT_DATA 2\nSCALARS radius double 1\nLOOKUP_TABLE default\n1.5e-3\n5e-4\n\
             SCALARS body_id double 1\nLOOKUP_TABLE default\n0\n0\n",
        )
        .unwrap();
        let (pos, r) = read_vtk_spheres(&p).unwrap();
        assert_eq!(pos, vec![[1e-3, 2e-3, 3e-3], [-4e-3, 0.0, 5e-3]]);
        assert_eq!(r, vec![1.5e-3, 5e-4]);
        // A truncated file names the line.
        std::fs::write(&p, "POINTS 3 double\n0 0 0\n").unwrap();
        let e = read_vtk_spheres(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("1 of 3 points"), "{e}");
    }

    #[test]
    fn csv_reader_picks_columns_and_names_bad_cells() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shear.csv");
        std::fs::write(
            &p,
            "load_index,load_N,time_s,displacement_m\n1e0,2e1,0e0,1e-3\n2,40,1,x\n",
        )
        .unwrap();
        let e = read_csv_columns(&p, &["load_index", "displacement_m"], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 3") && e.contains("displacement_m"), "{e}");
        std::fs::write(
            &p,
            "load_index,load_N,time_s,displacement_m\n1e0,2e1,0e0,1e-3\n",
        )
        .unwrap();
        let rows = read_csv_columns(&p, &["displacement_m", "load_N"], &[]).unwrap();
        assert_eq!(rows, vec![vec![1e-3, 20.0]]);
        let e = read_csv_columns(&p, &["shear_force_N"], &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("no column `shear_force_N`"), "{e}");
        // An optional column the file lacks reads as NaN.
        let rows = read_csv_columns(&p, &["load_N", "chute_mass_kg"], &["chute_mass_kg"]).unwrap();
        assert!(rows[0][0] == 20.0 && rows[0][1].is_nan(), "{rows:?}");
    }
}
