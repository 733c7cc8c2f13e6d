//! Renders a demflow calibration campaign as one self-contained HTML report.
//!
//! The CLI collects what the cache holds into a [`ReportData`] and calls
//! [`render_html`]; the result is a single HTML document with inline CSS and
//! inline SVG plots (drawn with `plotters`' SVG backend). It needs no
//! JavaScript, fonts, images or network: it opens offline in any browser.
//!
//! The renderer only draws. It does not fit, solve or read files; every
//! number it shows comes from the input, and every part that is absent is
//! shown as "not computed yet" with the command that computes it. It never
//! reads the clock, so the same input gives the same bytes.
//!
//! Every figure is a `<figure class="plot KIND" id="fig-…">`; the ids are
//! listed in [`FigureIds`] so that tests (and the CLI's) can check that a
//! report has every plot it should.
//!
//! For the caller:
//! - fill what the cache has and leave the rest `None`/empty; list the
//!   stages that have not run in [`ReportData::missing`], and set
//!   [`ReportData::run_command`] to the command that computes them;
//! - a design point that is planned but not simulated is a
//!   [`DesignPoint`] with `y: None` (drawn hollow, never as a value);
//! - units: parameters and responses carry their unit strings (printed
//!   verbatim on the axes); wall shear is in mm and Pa, validation in s and
//!   kg; a side view's lengths are in its `length_unit`;
//! - side views draw circles in the order given: sort far-to-near for a
//!   true side view. More than [`MAX_SIDE_VIEW_CIRCLES`] are thinned.
//!
//! ```
//! use demflow_report::*;
//!
//! let data = ReportData {
//!     campaign: "iron-ore".into(),
//!     run_command: Some("demflow run iron-ore.yaml".into()),
//!     one_d: vec![OneDStage {
//!         id: "stage1".into(),
//!         name: "Stage 1: wall friction".into(),
//!         parameter: Quantity { name: "μ_pw,s".into(), unit: "-".into() },
//!         response: Quantity { name: "φw".into(), unit: "deg".into() },
//!         points: vec![
//!             DesignPoint { x: 0.2, y: Some(13.8), node: None, round: 0 },
//!             DesignPoint { x: 0.9, y: None, node: None, round: 0 },
//!         ],
//!         ..Default::default()
//!     }],
//!     missing: vec![MissingStage { stage: "stage 1".into(), reason: "1 of 2 runs".into() }],
//!     ..Default::default()
//! };
//! let html = render_html(&data);
//! assert!(html.contains(r#"id="fig-oned-stage1""#));
//! assert!(html.contains("design point not simulated yet"));
//! ```

#![warn(missing_docs)]

mod contour;
mod data;
mod html;
mod plot;
mod tables;

pub use data::*;
pub use html::{FigureIds, figure_ids, render_html};

/// The most particles a side view draws; larger states are thinned to every
/// k-th circle (and the caption says so), to keep the file small.
pub const MAX_SIDE_VIEW_CIRCLES: usize = plot::MAX_CIRCLES;

use std::path::{Path, PathBuf};

/// Writing the report to disk failed.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The output directory could not be created.
    #[error("cannot create report directory {dir}: {source}")]
    CreateDir {
        /// The directory asked for.
        dir: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The HTML file could not be written.
    #[error("cannot write report file {file}: {source}")]
    Write {
        /// The file being written.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// Renders `data` and writes it to `dir/index.html` (creating `dir`),
/// returning the file's path. The file is written whole to a temporary
/// name first and then renamed, so a reader never sees half a report.
pub fn write_html(dir: &Path, data: &ReportData) -> Result<PathBuf, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError::CreateDir {
        dir: dir.to_path_buf(),
        source,
    })?;
    let file = dir.join("index.html");
    let tmp = dir.join(".index.html.tmp");
    std::fs::write(&tmp, render_html(data))
        .and_then(|_| std::fs::rename(&tmp, &file))
        .map_err(|source| WriteError::Write {
            file: file.clone(),
            source,
        })?;
    Ok(file)
}
