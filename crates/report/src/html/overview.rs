//! The top of the report: header (with the page's CSS), summary,
//! parameter table and the framework diagram.

use std::fmt::Write;

use crate::data::*;
use crate::plot::fmt_num;

use super::page::{Page, esc, status_cell};

pub(super) const CSS: &str = r#"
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

impl Page<'_> {
    pub(super) fn header(&mut self) {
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

    pub(super) fn summary(&mut self) {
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

    pub(super) fn parameters(&mut self) {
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

    pub(super) fn framework(&mut self) {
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
}
