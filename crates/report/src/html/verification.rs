//! The verification section.

use std::fmt::Write;

use crate::plot::{self, BarGroup, PALETTE, fmt_num};

use super::page::{Page, esc, opt_num};

impl Page<'_> {
    pub(super) fn verification(&mut self) {
        let d = self.data;
        self.section_start("verification", "Verification: simulated versus lab");
        if d.verification.is_empty() {
            self.missing_section("verification", "Verification");
            return;
        }
        self.out.push_str(
            r#"<table id="verification-table"><thead><tr><th>response</th><th>unit</th><th>simulated</th><th>lab</th><th>lab ±</th><th>difference</th><th>node</th></tr></thead><tbody>"#,
        );
        for r in &d.verification {
            let _ = write!(
                self.out,
                r#"<tr><td>{}</td><td>{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="key">{}</td></tr>"#,
                esc(&r.response),
                esc(&r.unit),
                r.simulated.map(fmt_num).unwrap_or_else(|| {
                    r#"<span class="status-missing">not computed</span>"#.into()
                }),
                opt_num(r.lab),
                opt_num(r.lab_uncertainty),
                r.percent_difference()
                    .map(|p| format!("{p:+.1} %"))
                    .unwrap_or_else(|| "–".into()),
                esc(r.node.as_deref().unwrap_or("–"))
            );
        }
        self.out.push_str("</tbody></table>");
        let cats: Vec<String> = d
            .verification
            .iter()
            .map(|r| format!("{} [{}]", r.response, r.unit))
            .collect();
        let group = BarGroup {
            name: "simulated − lab".into(),
            colour: PALETTE[0],
            values: d
                .verification
                .iter()
                .map(|r| r.percent_difference())
                .collect(),
            band: d
                .verification
                .iter()
                .map(|r| match (r.lab, r.lab_uncertainty) {
                    (Some(l), Some(u)) if l != 0.0 => Some(100.0 * u / l.abs()),
                    _ => None,
                })
                .collect(),
            band_around_value: false,
            band_name: Some("lab uncertainty, % of lab value".into()),
        };
        let id = self.figs.verification[0].clone();
        self.figure(
            &id,
            "verification",
            plot::hbars(
                &cats,
                &[group],
                "difference simulated − lab [% of lab]",
                true,
                &|v| format!("{v:+.1} %"),
            ),
            "Percentage difference of every verified response from its lab value; a bar inside the grey band lies within the lab uncertainty.",
        );
        self.section_end();
    }
}
