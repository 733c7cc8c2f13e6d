//! Sections that are one plain table ([`crate::TableSection`]): the
//! fixed-point rounds and the stage-coupling sensitivities.

use std::fmt::Write as _;

use crate::TableSection;

/// Appends each section: title, summary paragraph, table; every text
/// escaped with `esc`.
pub(crate) fn render(out: &mut String, sections: &[TableSection], esc: fn(&str) -> String) {
    for s in sections {
        let _ = write!(
            out,
            r#"<section id="{}"><h2>{}</h2><p>{}</p><table><thead><tr>"#,
            esc(&s.id),
            esc(&s.title),
            esc(&s.summary)
        );
        for h in &s.headers {
            let _ = write!(out, "<th>{}</th>", esc(h));
        }
        out.push_str("</tr></thead><tbody>");
        for r in &s.rows {
            out.push_str("<tr>");
            for c in r {
                let _ = write!(out, "<td>{}</td>", esc(c));
            }
            out.push_str("</tr>");
        }
        out.push_str("</tbody></table></section>\n");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_escaped_and_every_row_is_drawn() {
        let s = TableSection {
            id: "fixed-point".into(),
            title: "Fixed point".into(),
            summary: "converged <after> round 1".into(),
            headers: vec!["round".into(), "μ".into()],
            rows: vec![
                vec!["0".into(), "0.5".into()],
                vec!["1".into(), "0.6".into()],
            ],
        };
        let mut out = String::new();
        render(&mut out, &[s], |t| {
            t.replace('<', "&lt;").replace('>', "&gt;")
        });
        assert!(out.contains("converged &lt;after&gt; round 1"));
        assert_eq!(out.matches("<tr>").count(), 3);
        assert!(out.contains("<td>0.6</td>"));
    }
}
