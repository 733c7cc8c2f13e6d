//! Reads the time-series CSVs the rigs write (header row, then one row per
//! sample; empty cells for missing values).

use std::path::Path;

/// A series CSV: header and cells.
pub struct Series {
    /// Column names.
    pub header: Vec<String>,
    /// One row of cells per sample.
    pub rows: Vec<Vec<String>>,
}

impl Series {
    /// Reads `path`; every row must have as many cells as the header.
    pub fn read(path: &Path) -> Series {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .expect("a header")
            .split(',')
            .map(String::from)
            .collect();
        let rows: Vec<Vec<String>> = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        for (i, r) in rows.iter().enumerate() {
            assert_eq!(r.len(), header.len(), "{}: row {}", path.display(), i + 2);
        }
        Series { header, rows }
    }

    /// Index of column `name`.
    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    /// The cell of `row` in column `name`, as text.
    pub fn text(&self, row: usize, name: &str) -> &str {
        &self.rows[row][self.col(name)]
    }

    /// The cell of `row` in column `name`, as a number.
    pub fn num(&self, row: usize, name: &str) -> f64 {
        let cell = self.text(row, name);
        cell.parse()
            .unwrap_or_else(|_| panic!("{name}, row {}: `{cell}` is not a number", row + 2))
    }

    /// Column `name` as numbers.
    pub fn column(&self, name: &str) -> Vec<f64> {
        (0..self.rows.len()).map(|r| self.num(r, name)).collect()
    }

    /// Index of the last row.
    pub fn last(&self) -> usize {
        self.rows.len() - 1
    }
}
