//! The HTML page: sections, tables, figures and the framework diagram.

use std::collections::BTreeSet;
use std::fmt::Write;

use crate::data::*;
use crate::plot::{self, BarGroup, PALETTE, fmt_num};

const CSS: &str = r#"
:root { --fg:#1b1b1b; --muted:#666; --line:#d0d0d0; --warn:#8a5a00; --warnbg:#fff4d6; --miss:#6b6b6b; --missbg:#f1f1f1; --ok:#0a6b3d; --bad:#a31515; }
* { box-sizing: border-box; }
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; color: var(--fg); margin: 0; line-height: 1.45; background: #fafafa; }
header { background: #23395d; color: #fff; padding: 18px 28px; }
header h1 { margin: 0 0 4px 0; font-size: 1.6em; }
header .meta { opacity: 0.85; font-size: 0.95em; }
nav { background: #fff; border-bottom: 1px solid var(--line); padding: 8px 28px; font-size: 0.92em; }
nav a { margin-right: 14px; color: #23395d; text-decoration: none; }
main { padding: 10px 28px 40px 28px; max-width: 1700px; }
section { background: #fff; border: 1px solid var(--line); border-radius: 6px; margin: 18px 0; padding: 8px 20px 16px 20px; }
h2 { border-bottom: 2px solid #23395d; padding-bottom: 4px; }
h3 { margin-bottom: 6px; }
.figures { display: flex; flex-wrap: wrap; gap: 18px; }
figure.plot { margin: 0; border: 1px solid #e4e4e4; border-radius: 4px; padding: 8px; background: #fff; flex: 0 1 780px; }
figure.plot svg { max-width: 100%; height: auto; display: block; }
figure.plot.contour { flex-basis: 1060px; }
details.numbers { margin-top: 4px; }
.stage-block { flex: 0 1 800px; min-width: 0; }
.stage-block figure.plot { flex: none; }
details.numbers summary { cursor: pointer; color: #23395d; }
figure.plot.side-view { flex-basis: 840px; }
figcaption { font-size: 0.9em; color: #333; margin-top: 6px; }
table { border-collapse: collapse; margin: 8px 0; font-size: 0.92em; }
th, td { border: 1px solid var(--line); padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #eef1f6; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
code, .key { font-family: ui-monospace, "DejaVu Sans Mono", monospace; font-size: 0.9em; }
.key { word-break: break-all; }
.missing { background: var(--missbg); color: var(--miss); border-left: 4px solid #9a9a9a; padding: 8px 12px; margin: 8px 0; }
.warning { background: var(--warnbg); color: var(--warn); border-left: 4px solid #d89b00; padding: 8px 12px; margin: 8px 0; }
.plot-error { background: #fde8e8; color: var(--bad); border-left: 4px solid var(--bad); padding: 8px 12px; }
.status-computed { color: var(--ok); font-weight: 600; }
.status-missing { color: var(--miss); font-weight: 600; }
.status-failed { color: var(--bad); font-weight: 600; }
.framework { display: flex; align-items: stretch; gap: 10px; flex-wrap: wrap; }
.fw-inputs { display: flex; flex-direction: column; gap: 8px; flex: 0 1 300px; }
.fw-box { border: 2px solid #23395d; border-radius: 6px; padding: 6px 10px; background: #f4f7fb; }
.fw-box .n { display: inline-block; background: #23395d; color: #fff; border-radius: 50%; width: 1.6em; height: 1.6em; text-align: center; line-height: 1.6em; margin-right: 6px; font-weight: 700; }
.fw-box ul { margin: 4px 0 0 0; padding-left: 18px; font-size: 0.9em; }
.fw-arrow { align-self: center; font-size: 2em; color: #23395d; padding: 0 4px; }
.fw-stages { border: 2px solid #23395d; border-radius: 6px; padding: 6px 10px; flex: 1 1 500px; background: #f4f7fb; }
.fw-chain { display: flex; flex-wrap: wrap; align-items: center; gap: 6px; margin-top: 6px; }
.fw-stage { border: 1px solid #7a8aa5; border-radius: 5px; background: #fff; padding: 6px 8px; min-width: 150px; font-size: 0.9em; }
.fw-stage.missing-stage { border-style: dashed; color: var(--miss); }
.fw-stage.failed-stage { border-color: var(--bad); }
.fw-stage b { display: block; }
.swatch { display: inline-block; width: 12px; height: 12px; border-radius: 2px; vertical-align: middle; margin-right: 4px; }
"#;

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
fn slug(s: &str, fallback: &str) -> String {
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
struct Ids(BTreeSet<String>);

impl Ids {
    fn unique(&mut self, base: String) -> String {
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

/// Escapes text for HTML element content and attribute values.
fn esc(s: &str) -> String {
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
fn axis_text(q: &Quantity) -> String {
    match q.unit.trim() {
        "" => q.name.clone(),
        u => format!("{} [{}]", q.name, u),
    }
}

fn opt_num(v: Option<f64>) -> String {
    v.map(fmt_num).unwrap_or_else(|| "–".into())
}

fn status_cell(s: NodeStatus) -> &'static str {
    match s {
        NodeStatus::Computed => r#"<span class="status-computed">computed</span>"#,
        NodeStatus::Missing => r#"<span class="status-missing">missing</span>"#,
        NodeStatus::Failed => r#"<span class="status-failed">failed</span>"#,
    }
}

/// The page builder: output buffer plus the shared "run this" hint.
struct Page<'a> {
    out: String,
    data: &'a ReportData,
    figs: FigureIds,
}

impl Page<'_> {
    fn run_hint(&self) -> String {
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

    fn missing(&mut self, id: &str, what: &str) {
        let hint = esc(&self.run_hint());
        let _ = write!(
            self.out,
            r#"<div class="missing" id="missing-{id}">{}: not computed yet: run <code>{hint}</code></div>"#,
            esc(what)
        );
    }

    /// Ends a section that has nothing to show but the "not computed yet" note.
    fn missing_section(&mut self, id: &str, what: &str) {
        self.missing(id, what);
        self.section_end();
    }

    fn warnings(&mut self, ws: &[String]) {
        for w in ws {
            let _ = write!(self.out, r#"<div class="warning">⚠ {}</div>"#, esc(w));
        }
    }

    fn figure(&mut self, id: &str, kind: &str, svg: Result<String, String>, caption: &str) {
        let body = match svg {
            Ok(s) => s,
            Err(e) => format!(r#"<div class="plot-error">{}</div>"#, esc(&e)),
        };
        let _ = write!(
            self.out,
            r#"<figure class="plot {kind}" id="{id}">{body}<figcaption>{caption}</figcaption></figure>"#
        );
    }

    fn section_start(&mut self, id: &str, title: &str) {
        let _ = write!(self.out, r#"<section id="{id}"><h2>{}</h2>"#, esc(title));
    }

    fn section_end(&mut self) {
        self.out.push_str("</section>\n");
    }

    fn header(&mut self) {
        let d = self.data;
        let title = if d.campaign.is_empty() {
            "demflow calibration report".to_string()
        } else {
            format!("{} — demflow calibration report", d.campaign)
        };
        let engine = d
            .engine
            .as_ref()
            .map(|e| match &e.version {
                Some(v) => format!("{} {}", e.name, v),
                None => e.name.clone(),
            })
            .unwrap_or_else(|| "unknown engine".into());
        let _ = write!(
            self.out,
            r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{t}</title><style>{CSS}</style></head><body>
<header><h1>{t}</h1><div class="meta">engine: <b>{e}</b>{g}</div></header>
<nav><a href="#summary">Summary</a><a href="#parameters">Parameters</a><a href="#framework">Framework</a><a href="#stages-1d">1-D stages</a><a href="#pair-stage">Friction pair</a><a href="#wall-shear">Wall shear</a><a href="#verification">Verification</a><a href="#sensitivity">Sensitivity</a><a href="#validation">Validation</a><a href="#side-views">Particle states</a><a href="#provenance">Provenance</a></nav>
<main>
"##,
            t = esc(&title),
            e = esc(&engine),
            g = d
                .generated_at
                .as_ref()
                .map(|g| format!(" · generated {}", esc(g)))
                .unwrap_or_default(),
        );
    }

    fn summary(&mut self) {
        let d = self.data;
        self.section_start("summary", "Summary");
        if d.missing.is_empty() {
            self.out.push_str(
                r#"<p id="missing-stages">Every stage of the campaign is in the cache.</p>"#,
            );
        } else {
            let hint = esc(&self.run_hint());
            let _ = write!(
                self.out,
                r#"<div class="missing" id="missing-stages"><b>Not computed yet</b> (run <code>{hint}</code>):<ul>"#
            );
            for m in &d.missing {
                let _ = write!(
                    self.out,
                    "<li><b>{}</b>{}</li>",
                    esc(&m.stage),
                    if m.reason.is_empty() {
                        String::new()
                    } else {
                        format!(": {}", esc(&m.reason))
                    }
                );
            }
            self.out.push_str("</ul></div>");
        }
        // Every warning of the campaign, collected in one place.
        let mut all: Vec<String> = d.warnings.clone();
        for s in &d.one_d {
            all.extend(s.warnings.iter().map(|w| format!("{}: {w}", s.name)));
        }
        if let Some(p) = &d.pair {
            all.extend(p.warnings.iter().map(|w| format!("{}: {w}", p.name)));
        }
        if !all.is_empty() {
            self.out
                .push_str(r#"<div id="all-warnings"><h3>Warnings</h3>"#);
            self.warnings(&all);
            self.out.push_str("</div>");
        }
        self.section_end();
    }

    fn parameters(&mut self) {
        let d = self.data;
        self.section_start("parameters", "Calibrated parameter set");
        if d.parameters.is_empty() {
            self.missing_section("parameters", "Parameter set");
            return;
        }
        self.out.push_str(
            r#"<table id="parameter-table"><thead><tr><th>parameter</th><th>value</th><th>unit</th><th>source</th><th>R² of fit</th><th>95 % interval</th><th>design range</th><th>node</th></tr></thead><tbody>"#,
        );
        for p in &d.parameters {
            let sym = if p.symbol.is_empty() {
                &p.name
            } else {
                &p.symbol
            };
            let source = match p.source {
                ParameterSource::Literature => "literature",
                ParameterSource::LabTest => "lab test",
                ParameterSource::Stage => "calibrated",
                ParameterSource::Provisional => "provisional",
                ParameterSource::Unknown => "–",
            };
            let source = match &p.source_detail {
                Some(s) => format!("{source}: {}", esc(s)),
                None => source.to_string(),
            };
            let value = match p.value {
                Some(v) => fmt_num(v),
                None => r#"<span class="status-missing">not computed</span>"#.into(),
            };
            let range = |r: Option<[f64; 2]>| {
                r.map(|[a, b]| format!("[{}, {}]", fmt_num(a), fmt_num(b)))
                    .unwrap_or_else(|| "–".into())
            };
            let _ = write!(
                self.out,
                r#"<tr><td>{}</td><td class="num">{value}</td><td>{}</td><td>{source}</td><td class="num">{}</td><td class="num">{}</td><td class="num">{}</td><td class="key">{}</td></tr>"#,
                esc(sym),
                esc(&p.unit),
                p.r2.map(|r| format!("{r:.4}"))
                    .unwrap_or_else(|| "–".into()),
                range(p.ci95),
                range(p.design_range),
                esc(p.node.as_deref().unwrap_or("–")),
            );
        }
        self.out.push_str("</tbody></table>");
        self.section_end();
    }

    fn framework(&mut self) {
        let d = self.data;
        self.section_start("framework", "Calibration framework");
        let Some(fw) = &d.framework else {
            self.missing_section("framework", "Framework graph");
            return;
        };
        self.out
            .push_str(r#"<div class="framework" id="framework-graph"><div class="fw-inputs">"#);
        for b in &fw.boxes {
            let _ = write!(
                self.out,
                r#"<div class="fw-box" id="fw-box-{}"><span class="n">{}</span><b>{}</b><ul>"#,
                b.number,
                b.number,
                esc(&b.title)
            );
            for it in &b.items {
                let _ = write!(self.out, "<li>{}</li>", esc(it));
            }
            self.out.push_str("</ul></div>");
        }
        self.out.push_str(
            r#"</div><div class="fw-arrow">⟹</div><div class="fw-stages" id="fw-box-5"><span class="n" style="display:inline-block;background:#23395d;color:#fff;border-radius:50%;width:1.6em;height:1.6em;text-align:center;line-height:1.6em;margin-right:6px;font-weight:700">5</span><b>Sequential calibration (each stage uses every value fixed before it)</b><div class="fw-chain">"#,
        );
        let mut stages = fw.stages.clone();
        stages.sort_by_key(|s| s.number);
        for (i, s) in stages.iter().enumerate() {
            if i > 0 {
                self.out.push_str(r#"<span class="fw-arrow">→</span>"#);
            }
            let cls = match s.status {
                NodeStatus::Computed => "",
                NodeStatus::Missing => " missing-stage",
                NodeStatus::Failed => " failed-stage",
            };
            let _ = write!(
                self.out,
                r#"<div class="fw-stage{cls}" id="fw-stage-{}"><b>{}. {}</b>{}<br><span class="key">{}</span><br>{}</div>"#,
                s.number,
                s.number,
                esc(&s.name),
                esc(&s.calibrates.join(", ")),
                esc(&s.rig),
                status_cell(s.status)
            );
        }
        self.out.push_str("</div></div></div>");
        self.section_end();
    }

    fn one_d(&mut self) {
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
            if !s.rounds.is_empty() {
                let steps: Vec<String> = s
                    .rounds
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
                let _ = write!(
                    cap,
                    "; standard uncertainty of {}{}: {}",
                    esc(&s.parameter.name),
                    s.precision_target
                        .map(|t| format!(" (target {})", fmt_num(t)))
                        .unwrap_or_default(),
                    steps.join(", ")
                );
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

    fn pair(&mut self) {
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

    fn wall_shear(&mut self) {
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

    fn verification(&mut self) {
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

    fn sensitivity(&mut self) {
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

    fn validation(&mut self) {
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

    fn side_views(&mut self) {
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

    fn provenance(&mut self) {
        let d = self.data;
        self.section_start("provenance", "Provenance");
        if d.provenance.is_empty() {
            self.missing_section("provenance", "Provenance");
            return;
        }
        let computed = d
            .provenance
            .iter()
            .filter(|p| p.status == NodeStatus::Computed)
            .count();
        let wall: f64 = d.provenance.iter().filter_map(|p| p.wall_seconds).sum();
        let _ = write!(
            self.out,
            "<p>{computed} of {} nodes computed; total wall time {} s.</p>",
            d.provenance.len(),
            fmt_num(wall)
        );
        self.out.push_str(
            r#"<table id="provenance-table"><thead><tr><th>node</th><th>key</th><th>status</th><th>engine</th><th>settings</th><th>lab files (hash)</th><th>wall time [s]</th><th>note</th></tr></thead><tbody>"#,
        );
        for p in &d.provenance {
            let engine = match (&p.engine, &p.engine_version) {
                (Some(e), Some(v)) => format!("{} {}", esc(e), esc(v)),
                (Some(e), None) => esc(e),
                _ => "–".into(),
            };
            let files = if p.lab_files.is_empty() {
                "–".to_string()
            } else {
                p.lab_files
                    .iter()
                    .map(|f| {
                        format!(
                            "{} (<span class=\"key\">{}</span>)",
                            esc(&f.path),
                            esc(&f.hash)
                        )
                    })
                    .collect::<Vec<_>>()
                    .join("<br>")
            };
            let _ = write!(
                self.out,
                r#"<tr><td>{}</td><td class="key">{}</td><td>{}</td><td>{engine}</td><td>{}</td><td>{files}</td><td class="num">{}</td><td>{}</td></tr>"#,
                esc(&p.node_id),
                esc(&p.key),
                status_cell(p.status),
                esc(p.settings.as_deref().unwrap_or("–")),
                opt_num(p.wall_seconds),
                esc(p.message.as_deref().unwrap_or("")),
            );
        }
        self.out.push_str("</tbody></table>");
        self.section_end();
    }
}

/// A collapsed table of the numbers behind a plot, with their node keys
/// (`<details>` needs no script to open). Cells are already HTML.
fn details_table(summary: &str, headers: &[&str], rows: &[Vec<String>]) -> String {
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

fn key_cell(k: Option<&str>) -> String {
    format!(r#"<span class="key">{}</span>"#, esc(k.unwrap_or("–")))
}

fn plot_target() -> plotters::style::RGBColor {
    plotters::style::RGBColor(200, 30, 30)
}

fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// Renders the whole report as one self-contained HTML document.
///
/// Deterministic: the same `data` gives the same string. Never fails: a plot
/// that cannot be drawn is replaced by a message saying why, and every
/// absent part is shown as "not computed yet".
pub fn render_html(data: &ReportData) -> String {
    let mut page = Page {
        out: String::with_capacity(1 << 20),
        data,
        figs: figure_ids(data),
    };
    page.header();
    page.summary();
    page.parameters();
    page.framework();
    page.one_d();
    page.pair();
    page.wall_shear();
    page.verification();
    page.sensitivity();
    crate::tables::render(&mut page.out, &data.tables, esc);
    page.validation();
    page.side_views();
    page.provenance();
    page.out.push_str(
        "</main><footer style=\"padding:10px 28px;color:#666;font-size:0.85em\">Generated by demflow report from the cache; nothing was run to make it.</footer></body></html>\n",
    );
    page.out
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
