//! The provenance section: engine, node keys and statuses.

use std::fmt::Write;

use crate::data::*;
use crate::plot::fmt_num;

use super::page::{Page, esc, opt_num, status_cell};

impl Page<'_> {
    pub(super) fn provenance(&mut self) {
        let d = self.data;
        self.section_start("provenance", "Provenance");
        if d.provenance.is_empty() {
            self.missing_section("provenance", "Provenance");
            return;
        }
        let computed = d
            .provenance
            .iter()
            .filter(|p| p.status == NodeStatus::Computed)
            .count();
        let wall: f64 = d.provenance.iter().filter_map(|p| p.wall_seconds).sum();
        let _ = write!(
            self.out,
            "<p>{computed} of {} nodes computed; total wall time {} s.</p>",
            d.provenance.len(),
            fmt_num(wall)
        );
        self.out.push_str(
            r#"<table id="provenance-table"><thead><tr><th>node</th><th>key</th><th>status</th><th>engine</th><th>settings</th><th>lab files (hash)</th><th>wall time [s]</th><th>note</th></tr></thead><tbody>"#,
        );
        for p in &d.provenance {
            let engine = match (&p.engine, &p.engine_version) {
                (Some(e), Some(v)) => format!("{} {}", esc(e), esc(v)),
                (Some(e), None) => esc(e),
                _ => "–".into(),
            };
            let files = if p.lab_files.is_empty() {
                "–".to_string()
            } else {
                p.lab_files
                    .iter()
                    .map(|f| {
                        format!(
                            "{} (<span class=\"key\">{}</span>)",
                            esc(&f.path),
                            esc(&f.hash)
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("<br>")
            };
            let _ = write!(
                self.out,
                r#"<tr><td>{}</td><td class="key">{}</td><td>{}</td><td>{engine}</td><td>{}</td><td>{files}</td><td class="num">{}</td><td>{}</td></tr>"#,
                esc(&p.node_id),
                esc(&p.key),
                status_cell(p.status),
                esc(p.settings.as_deref().unwrap_or("–")),
                opt_num(p.wall_seconds),
                esc(p.message.as_deref().unwrap_or("")),
            );
        }
        self.out.push_str("</tbody></table>");
        self.section_end();
    }
}
