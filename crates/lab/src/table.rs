//! A small typed view of one lab CSV: header lookup, 1-based line numbers and
//! cell parsing with errors that point at the cell.

use std::path::{Path, PathBuf};

use crate::LabError;
use crate::input::LabInput;

/// One data row with the line it came from.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    /// 1-based line number in the file (of the row's first line).
    pub line: u64,
    /// Cells, trimmed.
    pub cells: Vec<String>,
}

/// A whole CSV file read into memory (lab files are a few hundred rows at most).
#[derive(Debug, Clone)]
pub(crate) struct Table {
    /// Resolved path, used in every error.
    pub path: PathBuf,
    /// Header names, trimmed.
    pub headers: Vec<String>,
    /// Data rows in file order.
    pub rows: Vec<Row>,
}

/// The csv reader only fails on input that is not UTF-8 (already excluded
/// by reading the file as a string) or on I/O; report whatever remains as a
/// malformed row at the position the reader gives.
fn csv_error(path: &Path, e: csv::Error) -> LabError {
    LabError::MalformedRow {
        path: path.to_path_buf(),
        line: e.position().map_or(0, |p| p.line()),
        column: "(row)".into(),
        text: String::new(),
        expected: format!("a well-formed CSV record ({e})"),
    }
}

impl Table {
    /// Parse `rel` (as written in the test) from the bytes `input` holds
    /// for it. A file with a header and no rows is an error: every test
    /// needs at least one measurement.
    pub fn read(input: &LabInput, rel: &Path) -> Result<Table, LabError> {
        let (path, bytes) = input.get(rel)?;
        let text = match std::str::from_utf8(bytes) {
            Ok(t) => t,
            Err(e) => {
                return Err(LabError::Io {
                    path,
                    source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
                });
            }
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            // Row length is checked below so that the error names the line
            // and the expected field count in our own words.
            .flexible(true)
            .from_reader(text.as_bytes());
        let headers: Vec<String> = reader
            .headers()
            .map_err(|e| csv_error(&path, e))?
            .iter()
            .map(str::to_owned)
            .collect();
        for (j, h) in headers.iter().enumerate() {
            if let Some(i) = headers[..j].iter().position(|x| x == h) {
                return Err(LabError::DuplicateColumn {
                    path,
                    column: h.clone(),
                    first: i + 1,
                    second: j + 1,
                });
            }
        }
        let mut rows = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(|e| csv_error(&path, e))?;
            // The csv reader's position of a record that follows blank lines
            // points at the first blank line, so skip line breaks from there
            // and count newlines up to the record's first byte.
            let line = rec.position().map_or(0, |p| {
                let bytes = text.as_bytes();
                let mut start = (p.byte() as usize).min(bytes.len());
                while start < bytes.len() && (bytes[start] == b'\n' || bytes[start] == b'\r') {
                    start += 1;
                }
                1 + bytes[..start].iter().filter(|&&b| b == b'\n').count() as u64
            });
            if rec.len() != headers.len() {
                return Err(LabError::MalformedRow {
                    path,
                    line,
                    column: "(row)".into(),
                    text: rec.iter().collect::<Vec<_>>().join(","),
                    expected: format!(
                        "{} comma-separated fields ({})",
                        headers.len(),
                        headers.join(", ")
                    ),
                });
            }
            rows.push(Row {
                line,
                cells: rec.iter().map(str::to_owned).collect(),
            });
        }
        if rows.is_empty() {
            return Err(LabError::NoData { path });
        }
        Ok(Table {
            path,
            headers,
            rows,
        })
    }

    /// Index of a required column.
    pub fn col(&self, name: &str) -> Result<usize, LabError> {
        self.opt_col(name).ok_or_else(|| LabError::MissingColumn {
            path: self.path.clone(),
            column: name.to_owned(),
            present: self.headers.clone(),
        })
    }

    /// Index of an optional column.
    pub fn opt_col(&self, name: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == name)
    }

    /// A required finite number.
    pub fn num(&self, row: &Row, col: usize, expected: &str) -> Result<f64, LabError> {
        self.opt_num(row, col, expected)?
            .ok_or_else(|| self.malformed(row, col, expected))
    }

    /// A finite number, or `None` for an empty cell (missing data).
    pub fn opt_num(&self, row: &Row, col: usize, expected: &str) -> Result<Option<f64>, LabError> {
        let text = &row.cells[col];
        if text.is_empty() {
            return Ok(None);
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Some(v)),
            _ => Err(self.malformed(row, col, expected)),
        }
    }

    /// A required non-negative integer (replicate counts).
    pub fn count(&self, row: &Row, col: usize, expected: &str) -> Result<usize, LabError> {
        row.cells[col]
            .parse::<usize>()
            .map_err(|_| self.malformed(row, col, expected))
    }

    /// The malformed-cell error for `row`/`col`.
    pub fn malformed(&self, row: &Row, col: usize, expected: &str) -> LabError {
        LabError::MalformedRow {
            path: self.path.clone(),
            line: row.line,
            column: self.headers[col].clone(),
            text: row.cells[col].clone(),
            expected: expected.to_owned(),
        }
    }

    /// An unphysical-value error for `row`.
    pub fn unphysical(&self, row: &Row, what: impl Into<String>) -> LabError {
        LabError::Unphysical {
            path: self.path.clone(),
            line: Some(row.line),
            what: what.into(),
        }
    }

    /// Rows whose column `col` equals `value`; `NoRowsSelected` (listing the
    /// values present) when none does.
    pub fn select(&self, col: usize, value: &str) -> Result<Vec<&Row>, LabError> {
        let rows: Vec<&Row> = self.rows.iter().filter(|r| r.cells[col] == value).collect();
        if rows.is_empty() {
            return Err(LabError::NoRowsSelected {
                path: self.path.clone(),
                selector: format!("{} = {value:?}", self.headers[col]),
                present: self.distinct(&[col]),
            });
        }
        Ok(rows)
    }

    /// Distinct values (joined with `/` for several columns) in file order.
    pub fn distinct(&self, cols: &[usize]) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        for r in &self.rows {
            let v = cols
                .iter()
                .map(|&c| r.cells[c].as_str())
                .collect::<Vec<_>>()
                .join("/");
            if !out.contains(&v) {
                out.push(v);
            }
        }
        out
    }
}

/// Check that an angle read in the lab lies in [0°, 90°).
pub(crate) fn check_angle(t: &Table, row: &Row, col: usize, deg: f64) -> Result<(), LabError> {
    if !(0.0..90.0).contains(&deg) {
        return Err(t.unphysical(
            row,
            format!(
                "{} = {deg}°: an angle must lie in [0, 90) degrees",
                t.headers[col]
            ),
        ));
    }
    Ok(())
}
