//! The pair calibration stages' section.

use std::fmt::Write;

use crate::data::*;
use crate::plot::{self, PALETTE, fmt_num};

use super::page::{precision_steps, Page, axis_text, details_table, esc, hex, key_cell};

impl Page<'_> {
    pub(super) fn pair(&mut self) {
        let d = self.data;
        self.section_start("pair-stage", "Two-parameter stage: response surfaces");
        let Some(p) = &d.pair else {
            self.missing_section("pair-stage", "Friction pair (response surfaces)");
            return;
        };
        let _ = write!(self.out, "<h3>{}</h3>", esc(&p.name));
        self.warnings(&p.warnings);
        let mut info = Vec::new();
        if let Some(s) = p.solution {
            info.push(format!(
                "calibrated point: {} = <b>{}</b>, {} = <b>{}</b>",
                esc(&p.x1.name),
                fmt_num(s.x1),
                esc(&p.x2.name),
                fmt_num(s.x2)
            ));
        } else {
            info.push("<b>no solution yet</b>".into());
        }
        if let Some(a) = p.crossing_angle_deg {
            info.push(format!(
                "the two target contours cross at <b>{a:.1}°</b> (90° pins the pair down best)"
            ));
        }
        match &p.region95 {
            Some(Region95::Ellipse {
                centre,
                semi_axes,
                angle_deg,
            }) => info.push(format!(
                "95 % region: ellipse centred at ({}, {}), semi-axes {} and {}, at {:.1}° to the {} axis",
                fmt_num(centre.x1),
                fmt_num(centre.x2),
                fmt_num(semi_axes[0]),
                fmt_num(semi_axes[1]),
                angle_deg,
                esc(&p.x1.name)
            )),
            Some(Region95::Polygon { points }) => {
                info.push(format!("95 % region: polygon of {} vertices", points.len()))
            }
            None => {}
        }
        for (q, (rounds, target)) in [&p.x1, &p.x2]
            .into_iter()
            .zip(p.rounds.iter().zip(p.precision_targets))
        {
            info.extend(precision_steps(&q.name, target, rounds));
        }
        let _ = write!(self.out, r#"<p id="pair-summary">{}.</p>"#, info.join("; "));
        if p.surfaces.is_empty() {
            self.missing("pair-surfaces", "Response surfaces");
        }
        let ids = self.figs.contours.clone();
        self.out.push_str(r#"<div class="figures">"#);
        for (k, (s, id)) in p.surfaces.iter().zip(&ids).enumerate() {
            if s.coeffs.is_none() {
                self.missing(
                    &format!("{id}-fit"),
                    &format!("Surface of {}", s.response.name),
                );
            }
            let b = s
                .coeffs
                .map(|b| {
                    format!(
                        "y = {} + {}·x1 + {}·x2 + {}·x1² + {}·x2² + {}·x1·x2",
                        fmt_num(b[0]),
                        fmt_num(b[1]),
                        fmt_num(b[2]),
                        fmt_num(b[3]),
                        fmt_num(b[4]),
                        fmt_num(b[5])
                    )
                })
                .unwrap_or_else(|| "not fitted yet".into());
            let cap = format!(
                r#"<span class="swatch" style="background:{}"></span>Response surface of <b>{}</b> [{}] over the design box (x1 = {}, x2 = {}): {b}; 2nd-order R² = {}, 1st-order R² = {}{}. Thick lines: the lab-target contour of each response; their intersection is the calibrated point."#,
                hex(PALETTE[k % PALETTE.len()]),
                esc(&s.response.name),
                esc(&s.response.unit),
                esc(&p.x1.name),
                esc(&p.x2.name),
                s.r2.map(|r| format!("{r:.4}"))
                    .unwrap_or_else(|| "–".into()),
                s.r2_first_order
                    .map(|r| format!("{r:.4}"))
                    .unwrap_or_else(|| "–".into()),
                s.target
                    .as_ref()
                    .map(|t| format!(
                        "; lab target {}{} {}",
                        fmt_num(t.value),
                        t.uncertainty
                            .map(|u| format!(" ± {}", fmt_num(u)))
                            .unwrap_or_default(),
                        esc(&s.response.unit)
                    ))
                    .unwrap_or_default(),
            );
            let rows: Vec<Vec<String>> = s
                .points
                .iter()
                .map(|pt| {
                    vec![
                        fmt_num(pt.x1),
                        fmt_num(pt.x2),
                        pt.y.map(fmt_num)
                            .unwrap_or_else(|| "not simulated yet".into()),
                        key_cell(pt.node.as_deref()),
                    ]
                })
                .collect();
            let cap = cap
                + &details_table(
                    "CCD points and node keys",
                    &[
                        &axis_text(&p.x1),
                        &axis_text(&p.x2),
                        &axis_text(&s.response),
                        "node key",
                    ],
                    &rows,
                );
            self.figure(id, "contour", plot::contour(p, k), &cap);
        }
        self.out.push_str("</div>");
        self.section_end();
    }
}
