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

mod contour;
mod data;
mod html;
mod plot;

pub use data::*;
pub use html::{FigureIds, figure_ids, render_html};

/// The most particles a side view draws; larger states are thinned to every
/// k-th circle (and the caption says so), to keep the file small.
pub const MAX_SIDE_VIEW_CIRCLES: usize = plot::MAX_CIRCLES;
