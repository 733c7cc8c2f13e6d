//! The 1-D calibration stages' section.

use std::fmt::Write;

use crate::plot::{self, fmt_num};

use super::page::{precision_steps, Page, axis_text, details_table, esc, key_cell};

impl Page<'_> {
    pub(super) fn one_d(&mut self) {
        let d = self.data;
        self.section_start("stages-1d", "One-parameter calibration stages");
        if d.one_d.is_empty() {
            self.missing("stages-1d", "One-parameter stages");
        }
        let ids = self.figs.one_d.clone();
        self.out.push_str(r#"<div class="figures">"#);
        for (s, id) in d.one_d.iter().zip(&ids) {
            self.out.push_str(r#"<div class="stage-block">"#);
            let _ = write!(self.out, "<h3>{}</h3>", esc(&s.name));
            self.warnings(&s.warnings);
            let have_data = s.points.iter().any(|p| p.y.is_some()) || !s.fits.is_empty();
            if !have_data {
                self.missing(&format!("{id}-data"), &s.name);
            }
            let mut cap = format!(
                "{} versus {}: simulated design points",
                esc(&s.response.name),
                esc(&s.parameter.name)
            );
            for f in &s.fits {
                let _ = write!(
                    cap,
                    "; {} fit R² = {}",
                    match f.order {
                        1 => "1st-order".to_string(),
                        2 => "2nd-order".to_string(),
                        n => format!("order-{n}"),
                    },
                    f.r2.map(|r| format!("{r:.4}"))
                        .unwrap_or_else(|| "–".into())
                );
            }
            if let Some(t) = &s.target {
                let _ = write!(
                    cap,
                    "; lab target {}{} {}",
                    fmt_num(t.value),
                    t.uncertainty
                        .map(|u| format!(" ± {}", fmt_num(u)))
                        .unwrap_or_default(),
                    esc(&s.response.unit)
                );
            }
            match s.solution {
                Some(sol) => {
                    let _ = write!(
                        cap,
                        "; solution {} = <b>{}</b>{}",
                        esc(&s.parameter.name),
                        fmt_num(sol.x),
                        match (sol.lo95, sol.hi95) {
                            (Some(a), Some(b)) =>
                                format!(" (95 % interval {} – {})", fmt_num(a), fmt_num(b)),
                            _ => String::new(),
                        }
                    );
                }
                None => cap.push_str("; <b>no solution yet</b>"),
            }
            let missing_pts = s.points.iter().filter(|p| p.y.is_none()).count();
            if missing_pts > 0 {
                let _ = write!(
                    cap,
                    "; {missing_pts} of {} design points not simulated yet",
                    s.points.len()
                );
            }
            if let Some(t) = precision_steps(&s.parameter.name, s.precision_target, &s.rounds) {
                let _ = write!(cap, "; {t}");
            }
            cap.push('.');
            let rows: Vec<Vec<String>> = s
                .points
                .iter()
                .map(|p| {
                    vec![
                        fmt_num(p.x),
                        p.y.map(fmt_num)
                            .unwrap_or_else(|| "not simulated yet".into()),
                        if p.round == 0 {
                            "initial".to_string()
                        } else {
                            format!("round {}", p.round)
                        },
                        key_cell(p.node.as_deref()),
                    ]
                })
                .collect();
            cap.push_str(&details_table(
                "design points and node keys",
                &[
                    &axis_text(&s.parameter),
                    &axis_text(&s.response),
                    "added in",
                    "node key",
                ],
                &rows,
            ));
            self.figure(id, "oned", plot::one_d(s), &cap);
            self.out.push_str("</div>");
        }
        self.out.push_str("</div>");
        self.section_end();
    }
}
