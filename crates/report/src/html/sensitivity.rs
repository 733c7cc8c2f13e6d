//! The sensitivity section.

use crate::plot::{self, BarGroup, PALETTE, fmt_num};

use super::page::{Page, details_table, esc, key_cell};

impl Page<'_> {
    pub(super) fn sensitivity(&mut self) {
        let d = self.data;
        self.section_start("sensitivity", "Sensitivity (one at a time)");
        if d.sensitivity.is_empty() {
            self.missing_section("sensitivity", "Sensitivity study");
            return;
        }
        let ids = self.figs.sensitivity.clone();
        self.out.push_str(r#"<div class="figures">"#);
        for (s, id) in d.sensitivity.iter().zip(&ids) {
            let cats: Vec<String> = s.entries.iter().map(|e| e.label.clone()).collect();
            let group = BarGroup {
                name: "deviation".into(),
                colour: PALETTE[1],
                values: s.entries.iter().map(|e| e.deviation_pct).collect(),
                band: Vec::new(),
                band_around_value: false,
                band_name: None,
            };
            let cap = format!(
                "Deviation of <b>{}</b> from the run at calibrated values{} when one parameter at a time is changed.",
                esc(&s.response.name),
                s.baseline
                    .map(|b| format!(" ({} {})", fmt_num(b), esc(&s.response.unit)))
                    .unwrap_or_default()
            );
            let rows: Vec<Vec<String>> = s
                .entries
                .iter()
                .map(|e| {
                    vec![
                        esc(&e.label),
                        e.deviation_pct
                            .map(|d| format!("{d:+.2} %"))
                            .unwrap_or_else(|| "not computed".into()),
                        key_cell(e.node.as_deref()),
                    ]
                })
                .collect();
            let cap = cap
                + &details_table(
                    "values and node keys",
                    &["change", "deviation", "node key"],
                    &rows,
                );
            self.figure(
                id,
                "sensitivity",
                plot::hbars(
                    &cats,
                    &[group],
                    &format!("deviation of {} [%]", s.response.name),
                    true,
                    &|v| format!("{v:+.1} %"),
                ),
                &cap,
            );
        }
        self.out.push_str("</div>");
        self.section_end();
    }
}
