//! The one error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong while processing one lab test.
///
/// Every variant names the file (as resolved against the campaign directory)
/// and, where a row is at fault, its 1-based line number in that file, so a
/// technician can open the CSV and go straight to the bad cell.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// The CSV named in the campaign does not exist.
    #[error(
        "lab data file `{path}` not found (looked for `{resolved}`): lab file paths are relative \
         to the directory of the campaign file"
    )]
    MissingFile {
        /// The path exactly as written in the campaign.
        path: PathBuf,
        /// `path` joined to the campaign directory.
        resolved: PathBuf,
    },

    /// The file exists but cannot be read (permissions, not UTF-8, ...).
    #[error("cannot read lab data file `{path}`: {source}")]
    Io {
        /// The resolved path.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },

    /// The path names something that is not a data file (a directory, a
    /// device such as `/dev/zero`, a FIFO) or a file over the size limit.
    #[error("refusing to read lab data file `{path}`: {reason}")]
    Refused {
        /// The resolved path.
        path: PathBuf,
        /// Why (not a regular file, too large).
        reason: String,
    },

    /// Two columns of the header row have the same name, so which one a
    /// test reads would be arbitrary.
    #[error("{path}: column `{column}` appears twice in the header (columns {first} and {second})")]
    DuplicateColumn {
        /// The resolved path.
        path: PathBuf,
        /// The repeated name.
        column: String,
        /// 1-based position of its first occurrence.
        first: usize,
        /// 1-based position of the repeat.
        second: usize,
    },

    /// A required column is absent from the header row.
    #[error("{path}: missing column `{column}` (columns present: {})", present.join(", "))]
    MissingColumn {
        /// The resolved path.
        path: PathBuf,
        /// The column this test needs.
        column: String,
        /// The header row as read.
        present: Vec<String>,
    },

    /// A cell cannot be read as the value its column holds.
    #[error("{path}:{line}: column `{column}`: cannot read {text:?}: expected {expected}")]
    MalformedRow {
        /// The resolved path.
        path: PathBuf,
        /// 1-based line number in the file.
        line: u64,
        /// The column name (or `(row)` when the row has the wrong number of fields).
        column: String,
        /// The offending text.
        text: String,
        /// What the cell should contain.
        expected: String,
    },

    /// The file has a header but no data rows.
    #[error("{path}: no data rows (only a header)")]
    NoData {
        /// The resolved path.
        path: PathBuf,
    },

    /// The selector of the test (material, test name, ...) matches no row.
    #[error("{path}: no rows selected by {selector} (values present: {})", present.join(", "))]
    NoRowsSelected {
        /// The resolved path.
        path: PathBuf,
        /// The selector as `column = value` pairs.
        selector: String,
        /// The distinct values (or value combinations) the file does hold.
        present: Vec<String>,
    },

    /// The selector matches several rows where exactly one is needed.
    #[error(
        "{path}: {selector} matches {} rows (lines {}); add a selector (e.g. `material`) to pick one",
        lines.len(),
        lines.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
    )]
    AmbiguousSelection {
        /// The resolved path.
        path: PathBuf,
        /// The selector as `column = value` pairs.
        selector: String,
        /// The 1-based lines of all matching rows.
        lines: Vec<u64>,
    },

    /// A value that parses but cannot be physical (rebound above the drop
    /// height, negative mass, an angle outside [0°, 90°), ...).
    #[error("{path}{}: unphysical value: {what}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Unphysical {
        /// The resolved path.
        path: PathBuf,
        /// 1-based line of the row, when one row is at fault.
        line: Option<u64>,
        /// What is wrong and what is expected.
        what: String,
    },

    /// The test specification in the campaign is inconsistent.
    #[error("invalid `{kind}` lab test: {message}")]
    InvalidSpec {
        /// The `kind` of the test.
        kind: &'static str,
        /// What is wrong and how to fix it.
        message: String,
    },

    /// A least-squares fit failed (too few load steps, all at one stress, ...).
    #[error("{path}: fit of {what} failed: {source}")]
    Fit {
        /// The resolved path.
        path: PathBuf,
        /// What was being fitted.
        what: String,
        /// The fit crate's error.
        #[source]
        source: demflow_fit::FitError,
    },
}
