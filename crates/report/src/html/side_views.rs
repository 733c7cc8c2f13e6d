//! The side views section.

use std::fmt::Write;

use crate::plot::{self};

use super::page::{Page, esc};

impl Page<'_> {
    pub(super) fn side_views(&mut self) {
        let d = self.data;
        self.section_start("side-views", "Final particle states (side views)");
        if d.side_views.is_empty() {
            self.missing_section("side-views", "Particle states");
            return;
        }
        let ids = self.figs.side_views.clone();
        self.out.push_str(r#"<div class="figures">"#);
        for (v, id) in d.side_views.iter().zip(&ids) {
            let n = v.circles.len();
            let mut cap = format!(
                "{}: side view (x–z projection) of the final state, {} particles coloured by {}",
                esc(&v.title),
                n,
                esc(&v.colour_by.name)
            );
            if n > plot::MAX_CIRCLES {
                let stride = n.div_ceil(plot::MAX_CIRCLES);
                let _ = write!(cap, " (1 in {stride} drawn)");
            }
            for l in &v.lines {
                let _ = write!(cap, "; {}", esc(&l.label));
            }
            if let Some(k) = &v.node {
                let _ = write!(cap, r#"; node <span class="key">{}</span>"#, esc(k));
            }
            cap.push('.');
            let svg = if n == 0 {
                Err("no particles in this state".into())
            } else {
                plot::side_view(v)
            };
            self.figure(id, "side-view", svg, &cap);
        }
        self.out.push_str("</div>");
        self.section_end();
    }
}
