//! The figure ids of a report: one per plot, unique, derived from the
//! stage and rig names.

use std::collections::BTreeSet;

use crate::data::*;

/// The ids of the figures a report contains, in page order, grouped by
/// section. Use it to check that a rendered report has every plot.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FigureIds {
    /// `fig-oned-{stage id}` per 1-D stage.
    pub one_d: Vec<String>,
    /// `fig-pair-{stage id}-surface-{k}` per response surface.
    pub contours: Vec<String>,
    /// `fig-wall-shear-series` and `fig-wall-shear-locus`.
    pub wall_shear: Vec<String>,
    /// `fig-verification`.
    pub verification: Vec<String>,
    /// `fig-sensitivity-{id}` per response.
    pub sensitivity: Vec<String>,
    /// `fig-silo-{id}`, `fig-chute`, `fig-chute-series`.
    pub validation: Vec<String>,
    /// `fig-side-{id}` per side view.
    pub side_views: Vec<String>,
}

impl FigureIds {
    /// All ids in page order.
    pub fn all(&self) -> Vec<String> {
        [
            &self.one_d,
            &self.contours,
            &self.wall_shear,
            &self.verification,
            &self.sensitivity,
            &self.validation,
            &self.side_views,
        ]
        .into_iter()
        .flatten()
        .cloned()
        .collect()
    }
}

/// Turns free text into an HTML id fragment: ASCII letters (lower-cased),
/// digits, `-` and `_` kept, every run of other characters replaced by one `-`.
pub(super) fn slug(s: &str, fallback: &str) -> String {
    let out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    // Runs of replaced characters collapse to one dash.
    let mut collapsed = String::with_capacity(out.len());
    for c in out.chars() {
        if !(c == '-' && collapsed.ends_with('-')) {
            collapsed.push(c);
        }
    }
    let out = collapsed.trim_matches('-').to_string();
    if out.is_empty() {
        fallback.to_string()
    } else {
        out
    }
}

/// Hands out unique ids: a repeated slug gets `-2`, `-3`, … appended.
#[derive(Default)]
pub(super) struct Ids(BTreeSet<String>);

impl Ids {
    pub(super) fn unique(&mut self, base: String) -> String {
        let mut id = base.clone();
        let mut k = 2;
        while !self.0.insert(id.clone()) {
            id = format!("{base}-{k}");
            k += 1;
        }
        id
    }
}

/// The figure ids [`render_html`] gives `data`'s plots. A plot whose data
/// is absent altogether has no figure (a "not computed" note instead).
pub fn figure_ids(data: &ReportData) -> FigureIds {
    let mut ids = Ids::default();
    let mut f = FigureIds::default();
    for (i, s) in data.one_d.iter().enumerate() {
        f.one_d.push(ids.unique(format!(
            "fig-oned-{}",
            slug(&s.id, &format!("stage{}", i + 1))
        )));
    }
    if let Some(p) = &data.pair {
        let sid = slug(&p.id, "pair");
        for k in 0..p.surfaces.len() {
            f.contours
                .push(ids.unique(format!("fig-pair-{sid}-surface-{}", k + 1)));
        }
    }
    if data.wall_shear.is_some() {
        f.wall_shear
            .push(ids.unique("fig-wall-shear-series".into()));
        f.wall_shear.push(ids.unique("fig-wall-shear-locus".into()));
    }
    if !data.verification.is_empty() {
        f.verification.push(ids.unique("fig-verification".into()));
    }
    for (i, s) in data.sensitivity.iter().enumerate() {
        let base = if s.id.is_empty() {
            &s.response.name
        } else {
            &s.id
        };
        f.sensitivity.push(ids.unique(format!(
            "fig-sensitivity-{}",
            slug(base, &format!("{}", i + 1))
        )));
    }
    if let Some(v) = &data.validation {
        for (i, s) in v.silo.iter().enumerate() {
            let base = if s.id.is_empty() { &s.title } else { &s.id };
            f.validation
                .push(ids.unique(format!("fig-silo-{}", slug(base, &format!("{}", i + 1)))));
        }
        if !v.chute.is_empty() {
            f.validation.push(ids.unique("fig-chute".into()));
        }
        if !v.chute_series.is_empty() {
            f.validation.push(ids.unique("fig-chute-series".into()));
        }
    }
    for (i, s) in data.side_views.iter().enumerate() {
        let base = if s.id.is_empty() { &s.title } else { &s.id };
        f.side_views
            .push(ids.unique(format!("fig-side-{}", slug(base, &format!("{}", i + 1)))));
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_are_ascii_ids_and_duplicates_are_numbered() {
        assert_eq!(slug("Stage 1: μ_pw,s", "x"), "stage-1-_pw-s");
        assert_eq!(slug("μ", "fallback"), "fallback");
        let mut ids = Ids::default();
        assert_eq!(ids.unique("a".into()), "a");
        assert_eq!(ids.unique("a".into()), "a-2");
        assert_eq!(ids.unique("a".into()), "a-3");
    }
}
