//! Writes the test suite's synthetic campaign report to the path given as
//! the first argument (default `sample-report.html`), to look at in a
//! browser.

#[path = "../tests/common/mod.rs"]
mod common;

fn main() -> std::io::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "sample-report.html".into());
    let which = std::env::args().nth(2).unwrap_or_default();
    let data = if which == "partial" {
        common::partial_report()
    } else {
        common::full_report()
    };
    std::fs::write(&path, demflow_report::render_html(&data))?;
    println!("wrote {path}");
    Ok(())
}
