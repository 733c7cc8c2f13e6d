//! Renders a demflow calibration campaign as one self-contained HTML report.
//!
//! Work in progress: the `ReportData` contract and `render_html` land next.
