//! The page builder and the HTML snippets every section uses: escaping,
//! table cells, the collapsed number tables, the "not computed yet" note.

use std::fmt::Write;

use crate::data::*;
use crate::plot::fmt_num;

use super::ids::FigureIds;

/// Escapes text for HTML element content and attribute values.
pub(super) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// `name [unit]` for table headers.
pub(super) fn axis_text(q: &Quantity) -> String {
    match q.unit.trim() {
        "" => q.name.clone(),
        u => format!("{} [{}]", q.name, u),
    }
}

pub(super) fn opt_num(v: Option<f64>) -> String {
    v.map(fmt_num).unwrap_or_else(|| "–".into())
}

pub(super) fn status_cell(s: NodeStatus) -> &'static str {
    match s {
        NodeStatus::Computed => r#"<span class="status-computed">computed</span>"#,
        NodeStatus::Missing => r#"<span class="status-missing">missing</span>"#,
        NodeStatus::Failed => r#"<span class="status-failed">failed</span>"#,
    }
}

/// The page builder: output buffer plus the shared "run this" hint.
pub(super) struct Page<'a> {
    pub(super) out: String,
    pub(super) data: &'a ReportData,
    pub(super) figs: FigureIds,
}

impl Page<'_> {
    pub(super) fn run_hint(&self) -> String {
        match &self.data.run_command {
            Some(c) if !c.trim().is_empty() => c.clone(),
            _ => format!(
                "demflow run {}",
                if self.data.campaign.is_empty() {
                    "<campaign>"
                } else {
                    &self.data.campaign
                }
            ),
        }
    }

    pub(super) fn missing(&mut self, id: &str, what: &str) {
        let hint = esc(&self.run_hint());
        let _ = write!(
            self.out,
            r#"<div class="missing" id="missing-{id}">{}: not computed yet: run <code>{hint}</code></div>"#,
            esc(what)
        );
    }

    /// Ends a section that has nothing to show but the "not computed yet" note.
    pub(super) fn missing_section(&mut self, id: &str, what: &str) {
        self.missing(id, what);
        self.section_end();
    }

    pub(super) fn warnings(&mut self, ws: &[String]) {
        for w in ws {
            let _ = write!(self.out, r#"<div class="warning">⚠ {}</div>"#, esc(w));
        }
    }

    pub(super) fn figure(
        &mut self,
        id: &str,
        kind: &str,
        svg: Result<String, String>,
        caption: &str,
    ) {
        let body = match svg {
            Ok(s) => s,
            Err(e) => format!(r#"<div class="plot-error">{}</div>"#, esc(&e)),
        };
        let _ = write!(
            self.out,
            r#"<figure class="plot {kind}" id="{id}">{body}<figcaption>{caption}</figcaption></figure>"#
        );
    }

    pub(super) fn section_start(&mut self, id: &str, title: &str) {
        let _ = write!(self.out, r#"<section id="{id}"><h2>{}</h2>"#, esc(title));
    }

    pub(super) fn section_end(&mut self) {
        self.out.push_str("</section>\n");
    }
}

/// A collapsed table of the numbers behind a plot, with their node keys
/// (`<details>` needs no script to open). Cells are already HTML.
pub(super) fn details_table(summary: &str, headers: &[&str], rows: &[Vec<String>]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let mut out = format!(
        r#"<details class="numbers"><summary>{}</summary><table><thead><tr>"#,
        esc(summary)
    );
    for h in headers {
        let _ = write!(out, "<th>{}</th>", esc(h));
    }
    out.push_str("</tr></thead><tbody>");
    for r in rows {
        out.push_str("<tr>");
        for c in r {
            let _ = write!(out, "<td>{c}</td>");
        }
        out.push_str("</tr>");
    }
    out.push_str("</tbody></table></details>");
    out
}

pub(super) fn key_cell(k: Option<&str>) -> String {
    format!(r#"<span class="key">{}</span>"#, esc(k.unwrap_or("–")))
}

pub(super) fn plot_target() -> plotters::style::RGBColor {
    plotters::style::RGBColor(200, 30, 30)
}

pub(super) fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_neutralises_markup() {
        assert_eq!(
            esc(r#"<a href="x">&'"#),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }
}

/// "standard uncertainty of μ (target t): σ₀ before round 1 (+4 points), …,
/// σ after n simulations (why it stopped)", or `None` without rounds.
pub(super) fn precision_steps(
    name: &str,
    target: Option<f64>,
    rounds: &[RoundStep],
) -> Option<String> {
    if rounds.is_empty() {
        return None;
    }
    let steps: Vec<String> = rounds
        .iter()
        .map(|r| {
            let sigma = r.sigma.map(fmt_num).unwrap_or_else(|| "–".into());
            let stop = r
                .stop_reason
                .as_deref()
                .map(|t| format!(" ({})", esc(t)))
                .unwrap_or_default();
            if r.added > 0 {
                format!(
                    "{sigma} before round {} (+{} points){stop}",
                    r.round, r.added
                )
            } else {
                format!("{sigma} after {} simulations{stop}", r.simulations)
            }
        })
        .collect();
    Some(format!(
        "standard uncertainty of {}{}: {}",
        esc(name),
        target
            .map(|t| format!(" (target {})", fmt_num(t)))
            .unwrap_or_default(),
        steps.join(", ")
    ))
}
