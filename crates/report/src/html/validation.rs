//! The validation section.

use std::fmt::Write;

use crate::data::*;
use crate::plot::{self, BarGroup, PALETTE, fmt_num};

use super::page::{Page, details_table, esc, key_cell, opt_num, plot_target};

impl Page<'_> {
    pub(super) fn validation(&mut self) {
        let d = self.data;
        self.section_start("validation", "Validation: silo and chute");
        let Some(v) = &d.validation else {
            self.missing_section("validation", "Validation");
            return;
        };
        let ids = self.figs.validation.clone();
        let mut ids = ids.iter();
        self.out.push_str(r#"<div class="figures">"#);
        if v.silo.is_empty() {
            self.missing("silo", "Silo discharge");
        }
        for s in &v.silo {
            let id = ids.next().cloned().unwrap_or_default();
            let mut series = Vec::new();
            if let Some(sim) = &s.simulated {
                series.push((sim, PALETTE[0]));
            }
            if let Some(lab) = &s.lab {
                series.push((lab, PALETTE[6]));
            }
            let mut rates = Vec::new();
            if let Some(r) = s.simulated_rate_kg_s {
                rates.push((
                    format!("simulated flow rate {} kg/s", fmt_num(r)),
                    r,
                    PALETTE[0],
                    true,
                ));
            }
            if let Some(r) = s.lab_rate_kg_s {
                rates.push((
                    format!("lab flow rate {} kg/s", fmt_num(r)),
                    r,
                    plot_target(),
                    false,
                ));
            }
            let diff = match (s.simulated_rate_kg_s, s.lab_rate_kg_s) {
                (Some(a), Some(b)) if b != 0.0 => {
                    format!(
                        " Simulated rate {:+.1} % from the lab rate.",
                        100.0 * (a - b) / b
                    )
                }
                _ => String::new(),
            };
            let cap = format!(
                "{}: mass remaining in the silo versus time; the rate lines have the slope of the simulated and the lab mean mass flow rate and start on the simulated curve at the start of the fit window.{diff}",
                esc(&s.title)
            );
            if s.simulated.is_none() {
                self.missing(&format!("{id}-sim"), &format!("{}: simulation", s.title));
            }
            if series.is_empty() {
                self.figure(
                    &id,
                    "validation",
                    Err("no mass series to draw".into()),
                    &cap,
                );
            } else {
                self.figure(
                    &id,
                    "validation",
                    plot::mass_time(&series, s.rate_window_s, &rates, "mass in silo [kg]"),
                    &cap,
                );
            }
        }
        if v.chute.is_empty() {
            self.missing("chute", "Chute remaining mass");
        } else {
            let id = ids.next().cloned().unwrap_or_default();
            let cats: Vec<String> = v.chute.iter().map(|c| c.label.clone()).collect();
            let groups = [
                BarGroup {
                    name: "simulated".into(),
                    colour: PALETTE[0],
                    values: v.chute.iter().map(|c| c.simulated_kg).collect(),
                    band: Vec::new(),
                    band_around_value: false,
                    band_name: None,
                },
                BarGroup {
                    name: "lab".into(),
                    colour: PALETTE[6],
                    values: v.chute.iter().map(|c| c.lab_kg).collect(),
                    band: v.chute.iter().map(|c| c.lab_uncertainty_kg).collect(),
                    band_around_value: true,
                    band_name: Some("lab uncertainty".into()),
                },
            ];
            let mut cap = String::from("Mass remaining on the chute, simulated versus lab");
            for c in &v.chute {
                if let (Some(s), Some(l)) = (c.simulated_kg, c.lab_kg)
                    && l != 0.0
                {
                    let _ = write!(cap, "; {}: {:+.1} %", esc(&c.label), 100.0 * (s - l) / l);
                }
            }
            cap.push('.');
            let rows: Vec<Vec<String>> = v
                .chute
                .iter()
                .map(|c| {
                    vec![
                        esc(&c.label),
                        opt_num(c.simulated_kg),
                        opt_num(c.lab_kg),
                        key_cell(c.node.as_deref()),
                    ]
                })
                .collect();
            cap.push_str(&details_table(
                "values and node keys",
                &["case", "simulated [kg]", "lab [kg]", "node key"],
                &rows,
            ));
            self.figure(
                &id,
                "validation",
                plot::hbars(
                    &cats,
                    &groups,
                    "mass remaining on the chute [kg]",
                    true,
                    &|v| format!("{} kg", fmt_num(v)),
                ),
                &cap,
            );
        }
        if !v.chute_series.is_empty() {
            let id = ids.next().cloned().unwrap_or_default();
            let series: Vec<(&MassSeries, _)> = v
                .chute_series
                .iter()
                .enumerate()
                .map(|(k, s)| (s, PALETTE[k % PALETTE.len()]))
                .collect();
            self.figure(
                &id,
                "validation",
                plot::mass_time(&series, None, &[], "mass on chute [kg]"),
                "Mass on the chute versus time.",
            );
        }
        self.out.push_str("</div>");
        self.section_end();
    }
}
