//! The wall-shear section.

use std::fmt::Write;

use crate::plot::{self, fmt_num};

use super::page::{Page, esc};

impl Page<'_> {
    pub(super) fn wall_shear(&mut self) {
        let d = self.data;
        self.section_start("wall-shear", "Wall shear (Jenike)");
        let Some(ws) = &d.wall_shear else {
            self.missing_section("wall-shear", "Wall shear detail");
            return;
        };
        if !ws.title.is_empty() {
            let _ = write!(self.out, "<h3>{}</h3>", esc(&ws.title));
        }
        for s in &ws.series {
            if s.displacement_mm.len() != s.shear_stress_pa.len() {
                self.warnings(&[format!(
                    "series {}: {} displacements but {} shear stresses; the extra samples are not drawn",
                    s.label,
                    s.displacement_mm.len(),
                    s.shear_stress_pa.len()
                )]);
            }
        }
        let ids = self.figs.wall_shear.clone();
        self.out.push_str(r#"<div class="figures">"#);
        let cap = match ws.window_mm {
            Some(w) => format!(
                "Shear stress versus liner displacement per normal load; grey band: averaging window {}–{} mm; dashed: window means.",
                fmt_num(w.lo),
                fmt_num(w.hi)
            ),
            None => "Shear stress versus liner displacement per normal load.".into(),
        };
        self.figure(&ids[0], "wall-shear", plot::shear_series(ws), &cap);
        self.figure(
            &ids[1],
            "wall-shear",
            plot::tau_sigma(ws),
            "Wall yield locus: window-mean shear stress versus normal stress, with the least-squares lines τ = a + b·σ; the angle of wall friction is φw = atan(b).",
        );
        self.out.push_str("</div>");
        self.section_end();
    }
}
