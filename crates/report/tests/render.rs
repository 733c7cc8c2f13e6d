//! The rendered page: every section and plot present, nothing external,
//! partial campaigns rendered with their gaps named.

mod common;

use demflow_report::*;

/// The text of the element `<TAG ... id="ID" ...> ... </TAG>` (first
/// closing tag after it; figures do not nest).
fn element<'a>(html: &'a str, tag: &str, id: &str) -> Option<&'a str> {
    let at = html.find(&format!(r#"id="{id}""#))?;
    let start = html[..at].rfind(&format!("<{tag}"))?;
    let end = html[at..].find(&format!("</{tag}>"))? + at;
    Some(&html[start..end])
}

/// The text content of every SVG `<text>` element of `svg`, joined by
/// spaces (a legend label wrapped over several lines reads as one).
fn svg_text(svg: &str) -> String {
    let mut out = Vec::new();
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        let Some(open_end) = rest[i..].find('>') else {
            break;
        };
        let body_start = i + open_end + 1;
        let Some(close) = rest[body_start..].find("</text>") else {
            break;
        };
        out.push(rest[body_start..body_start + close].trim().to_string());
        rest = &rest[body_start + close..];
    }
    out.join(" ")
}

fn figure<'a>(html: &'a str, id: &str) -> &'a str {
    element(html, "figure", id).unwrap_or_else(|| panic!("figure {id} missing"))
}

#[test]
fn full_report_has_every_section_and_plot() {
    let data = common::full_report();
    let html = render_html(&data);
    for section in [
        "summary",
        "parameters",
        "framework",
        "stages-1d",
        "pair-stage",
        "wall-shear",
        "verification",
        "sensitivity",
        "validation",
        "side-views",
        "provenance",
    ] {
        assert!(
            html.contains(&format!(r#"<section id="{section}">"#)),
            "section {section} missing"
        );
    }
    let ids = figure_ids(&data);
    assert_eq!(ids.one_d.len(), 4);
    assert_eq!(ids.contours.len(), 2);
    assert_eq!(ids.wall_shear.len(), 2);
    assert_eq!(ids.verification.len(), 1);
    assert_eq!(ids.sensitivity.len(), 2);
    // Two silos, the chute bars and the chute mass series.
    assert_eq!(ids.validation.len(), 4);
    assert_eq!(ids.side_views.len(), 3);
    for id in ids.all() {
        let fig = figure(&html, &id);
        assert!(fig.contains(r#"class="plot "#), "{id} has no plot class");
        assert!(fig.contains("<svg"), "{id} has no SVG");
        assert!(
            !fig.contains("plot-error"),
            "{id} failed to draw: {fig:.300}"
        );
    }
    // A full campaign names nothing as missing.
    assert!(!html.contains(r#"class="missing""#));
    assert!(html.contains("Every stage of the campaign is in the cache."));
    // Tables.
    for t in [
        "parameter-table",
        "verification-table",
        "provenance-table",
        "framework-graph",
    ] {
        assert!(html.contains(&format!(r#"id="{t}""#)), "{t} missing");
    }
}

#[test]
fn one_d_plot_shows_fits_target_solution_and_design_range() {
    let data = common::full_report();
    let html = render_html(&data);
    let s1 = &data.one_d[0];
    let fig = figure(&html, "fig-oned-stage1");
    let r2_1 = s1.fits[0].r2.unwrap();
    let r2_2 = s1.fits[1].r2.unwrap();
    assert!(fig.contains(&format!("1st order fit, R² = {r2_1:.4}")));
    assert!(fig.contains(&format!("2nd order fit, R² = {r2_2:.4}")));
    assert!(fig.contains("lab target 23.7 deg"));
    assert!(fig.contains("target uncertainty"));
    assert!(fig.contains("95 % interval of the calibrated value"));
    assert!(fig.contains("outside design range [0.2, 0.9]"));
    let x = s1.solution.unwrap().x;
    assert!(fig.contains(&format!("solution μ_pw,s = {}", fmt4(x))));
    // Axis labels with units.
    assert!(fig.contains("μ_pw,s [-]"));
    assert!(fig.contains("wall friction angle φw [deg]"));
    // Four simulated points drawn as filled circles of radius 5.
    assert!(fig.matches(r#"r="5""#).count() >= 4);
}

fn fmt4(v: f64) -> String {
    // The renderer prints ~4 significant digits; 0.4xx → 4 decimals.
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A precision round's points are drawn in their round's colour with a
/// legend entry each, apart from the CCD points, and the caption gives the
/// uncertainty of each parameter after each round.
#[test]
fn pair_rounds_get_their_own_markers_and_the_uncertainty_after_each_round() {
    let mut data = common::full_report();
    let pair = data.pair.as_mut().unwrap();
    for s in &mut pair.surfaces {
        let mut replicate = s.points[4].clone();
        replicate.round = 1;
        replicate.node = Some("round-1-replicate".into());
        let mut new_point = s.points[0].clone();
        new_point.round = 1;
        new_point.x1 += 0.05;
        s.points.extend([replicate, new_point]);
    }
    let step = |round, simulations, sigma, added| demflow_report::RoundStep {
        round,
        simulations,
        sigma: Some(sigma),
        added,
        stop_reason: None,
    };
    pair.rounds = [
        vec![step(1, 9, 0.08, 2), step(2, 11, 0.04, 0)],
        vec![step(1, 9, 0.11, 2), step(2, 11, 0.06, 0)],
    ];
    pair.precision_targets = [Some(0.05), Some(0.05)];
    let html = render_html(&data);
    for k in 1..=2 {
        let text = svg_text(figure(&html, &format!("fig-pair-stage2-surface-{k}")));
        assert!(text.contains("round 1: 2 points added"), "{text}");
        // The nine initial points are still the CCD's.
        assert!(text.contains("CCD points"));
    }
    assert!(
        html.contains("standard uncertainty of μ_pp,s (target 0.05): 0.08 before round 1 (+2 points), 0.04 after 11 simulations"),
        "caption"
    );
    assert!(html.contains("standard uncertainty of μ_pp,r (target 0.05)"));
}

#[test]
fn contour_plot_shows_both_target_contours_points_solution_and_region() {
    let data = common::full_report();
    let html = render_html(&data);
    for k in 1..=2 {
        let fig = figure(&html, &format!("fig-pair-stage2-surface-{k}"));
        let text = svg_text(fig);
        assert!(text.contains("lab-target contour: full-pipe angle of repose = 36 deg"));
        assert!(text.contains("lab-target contour: split-pipe angle of repose = 21 deg"));
        assert!(text.contains("95 % region of the solution"));
        assert!(text.contains("calibrated point: μ_pp,s = 0.5494, μ_pp,r = 0.6009"));
        assert!(text.contains("CCD points"));
        assert!(fig.contains("μ_pp,s [-]") && fig.contains("μ_pp,r [-]"));
        // The nine CCD values are printed beside their points.
        let pts = &data.pair.as_ref().unwrap().surfaces[k - 1].points;
        for p in pts {
            let label = demflow_report_fmt(p.y.unwrap());
            assert!(
                text.split(' ').any(|w| w == label),
                "CCD value {label} missing"
            );
        }
    }
    // The identifiability warning reaches the page (stage and summary).
    assert!(html.matches("the pair is poorly pinned down").count() >= 2);
    assert!(html.contains("cross at <b>"));
}

/// The renderer's number format for values of magnitude 10–100.
fn demflow_report_fmt(v: f64) -> String {
    let s = format!("{v:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[test]
fn verification_sensitivity_validation_and_side_views_are_drawn() {
    let data = common::full_report();
    let html = render_html(&data);
    let fig = figure(&html, "fig-verification");
    for r in &data.verification {
        assert!(fig.contains(&r.response), "{} missing", r.response);
        let p = r.percent_difference().unwrap();
        assert!(
            fig.contains(&format!("{p:+.1} %")),
            "difference {p} missing"
        );
    }
    // The table shows the same differences.
    let table = element(&html, "table", "verification-table").unwrap();
    assert!(table.contains("-0.2 %"));
    for s in &data.sensitivity {
        let fig = figure(&html, &format!("fig-sensitivity-{}", s.id));
        for e in &s.entries {
            assert!(fig.contains(&e.label));
        }
    }
    let silo = figure(&html, "fig-silo-dry");
    assert!(silo.contains("lab flow rate 1.03 kg/s"));
    assert!(silo.contains("simulated flow rate 1.22 kg/s"));
    assert!(silo.contains("mass in silo [kg]") && silo.contains("time [s]"));
    let chute = figure(&html, "fig-chute");
    assert!(chute.contains("0.83 kg") && chute.contains("0.61 kg"));
    // Side views: one SVG circle per particle (below the cap), and the
    // fitted flanks in the legend.
    let v = &data.side_views[0];
    let fig = figure(&html, "fig-side-full_pipe");
    assert!(fig.matches("<circle").count() >= v.circles.len());
    assert!(fig.contains("left flank 36.0°"));
    assert!(fig.contains("height [mm]"));
}

#[test]
fn wall_shear_plots_show_window_loads_and_locus() {
    let data = common::full_report();
    let html = render_html(&data);
    let fig = figure(&html, "fig-wall-shear-series");
    assert!(fig.contains("averaging window 3–4 mm"));
    for s in &data.wall_shear.as_ref().unwrap().series {
        assert!(fig.contains(&s.label));
    }
    let fig = figure(&html, "fig-wall-shear-locus");
    let f = &data.wall_shear.as_ref().unwrap().fits[0];
    let phi = f.slope.atan().to_degrees();
    assert!(fig.contains(&format!("φw = {phi:.1}°")));
    assert!(fig.contains("normal stress σ [Pa]"));
}

#[test]
fn provenance_lists_keys_engine_lab_hashes_and_wall_time() {
    let data = common::full_report();
    let html = render_html(&data);
    let table = element(&html, "table", "provenance-table").unwrap();
    for p in &data.provenance {
        assert!(table.contains(&p.key), "key {} missing", p.key);
    }
    assert!(table.contains("embedded 0.1.0"));
    assert!(table.contains("jenike_wall_shear_steps.csv"));
    assert!(table.contains("b3:9f1c2a7e"));
    assert!(table.contains("preset quick"));
}

#[test]
fn partial_report_names_what_is_missing_and_still_draws_the_rest() {
    let data = common::partial_report();
    let html = render_html(&data);
    let missing = element(&html, "div", "missing-stages").expect("missing-stages list");
    for m in &data.missing {
        assert!(missing.contains(&m.stage), "{} not listed", m.stage);
    }
    assert!(missing.contains("demflow run pipelines/iron-ore/campaign.yaml --preset quick"));
    for id in [
        "missing-pair-stage",
        "missing-verification",
        "missing-sensitivity",
        "missing-validation",
        "missing-side-views",
    ] {
        let el = element(&html, "div", id).unwrap_or_else(|| panic!("{id} missing"));
        assert!(el.contains("not computed yet"), "{id}: {el}");
    }
    // Stage 1 is complete; stage 3 has two of four points and no fit.
    assert!(!figure(&html, "fig-oned-stage1").contains("not simulated yet"));
    let s3 = figure(&html, "fig-oned-stage3");
    assert!(s3.contains("design point not simulated yet"));
    assert!(s3.contains("2 of 4 design points not simulated yet"));
    assert!(s3.contains("no solution yet"));
    assert!(!s3.contains("fit, R²"), "no fit may be drawn for stage 3");
    // Parameters not calibrated yet say so instead of showing a number.
    let table = element(&html, "table", "parameter-table").unwrap();
    // The five calibrated parameters after stage 1 (μ_pp,s, μ_pp,r, ρ_p,
    // ED_a, ED_c).
    assert_eq!(table.matches("not computed").count(), 5);
    // Framework marks the stages that have not run.
    assert_eq!(html.matches("fw-stage missing-stage").count(), 4);
    // Provenance marks the missing nodes.
    let prov = element(&html, "table", "provenance-table").unwrap();
    assert_eq!(prov.matches("status-missing").count(), 2);
}

#[test]
fn empty_report_renders_with_every_part_marked_missing() {
    let html = render_html(&ReportData::default());
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.trim_end().ends_with("</html>"));
    assert!(html.contains("demflow run &lt;campaign&gt;"));
    assert!(html.matches(r#"class="missing""#).count() >= 9);
    assert!(!html.contains("<figure"));
}

#[test]
fn report_is_self_contained() {
    for data in [common::full_report(), common::partial_report()] {
        let html = render_html(&data);
        // The only "http" is the SVG namespace name, which browsers never
        // fetch (it is an identifier, not a resource).
        let ns = r#"xmlns="http://www.w3.org/2000/svg""#;
        let svgs = html.matches("<svg").count();
        assert_eq!(html.matches("http").count(), html.matches(ns).count());
        assert_eq!(html.matches(ns).count(), svgs);
        let lower = html.to_lowercase();
        for forbidden in [
            "<script",
            "<link",
            "<img",
            "<iframe",
            "<object",
            "<embed",
            "src=",
            "url(",
            "@import",
            "@font-face",
            "//",
            "xlink:href",
        ] {
            let n = lower.matches(forbidden).count();
            // "//" appears only inside the namespace URL.
            let allowed = if forbidden == "//" { svgs } else { 0 };
            assert_eq!(n, allowed, "found {forbidden:?} {n} times");
        }
        // Internal links only.
        for (i, _) in html.match_indices("href=\"") {
            assert_eq!(&html[i + 6..i + 7], "#", "non-fragment href at {i}");
        }
    }
}

#[test]
fn text_is_escaped() {
    let mut data = common::partial_report();
    data.campaign = "<script>alert(1)</script>".into();
    data.one_d[0].name = "a & b <i>".into();
    // Text inside the SVG plots is escaped too.
    data.one_d[0].response.unit = "<u>".into();
    let html = render_html(&data);
    assert!(!html.contains("<u>"));
    assert!(figure(&html, "fig-oned-stage1").contains("[&lt;u&gt;]"));
    assert!(!html.contains("<script"));
    assert!(html.contains("&lt;script&gt;"));
    assert!(html.contains("a &amp; b &lt;i&gt;"));
}

#[test]
fn rendering_is_deterministic() {
    let data = common::full_report();
    assert_eq!(render_html(&data), render_html(&data));
}

#[test]
fn report_data_round_trips_through_json_and_accepts_partial_json() {
    let data = common::full_report();
    let json = serde_json::to_string(&data).unwrap();
    let back: ReportData = serde_json::from_str(&json).unwrap();
    // Exact: the dev-dependency enables serde_json's float_roundtrip.
    assert_eq!(back, data);
    // A CLI that knows only a few parts may send only those.
    let partial: ReportData = serde_json::from_str(
        r#"{"campaign": "c", "one_d": [{"id": "s1", "points": [{"x": 0.2}]}],
            "pair": {"region95": {"kind": "ellipse", "centre": {"x1": 0.5, "x2": 0.6},
                     "semi_axes": [0.1, 0.05], "angle_deg": 30}}}"#,
    )
    .unwrap();
    assert_eq!(partial.one_d[0].points[0].y, None);
    assert_eq!(partial.one_d[0].status, NodeStatus::Missing);
    let html = render_html(&partial);
    assert!(html.contains(r#"id="fig-oned-s1""#));
}

#[test]
fn degenerate_and_invalid_numbers_do_not_break_the_page() {
    let mut data = common::full_report();
    // NaN points, a zero-width design range, a single point.
    data.one_d[0].points[1].y = Some(f64::NAN);
    data.one_d[1].design_range = Some(Range { lo: 1.0, hi: 1.0 });
    data.one_d[2].points.truncate(1);
    data.one_d[2].fits.clear();
    // Mismatched series lengths.
    let ws = data.wall_shear.as_mut().unwrap();
    ws.series[0].shear_stress_pa.truncate(10);
    // A pair with no design box and no points cannot be drawn: it says so.
    let pair = data.pair.as_mut().unwrap();
    pair.design_box = None;
    for s in &mut pair.surfaces {
        s.points.clear();
    }
    // A side view with one particle.
    data.side_views[0].circles.truncate(1);
    data.side_views[0].lines.clear();
    let html = render_html(&data);
    assert!(html.contains("101 displacements but 10 shear stresses"));
    let fig = figure(&html, "fig-pair-stage2-surface-1");
    assert!(fig.contains("plot-error") && fig.contains("no design box"));
    for id in [
        "fig-oned-stage1",
        "fig-oned-stage3",
        "fig-oned-stage4",
        "fig-side-full_pipe",
    ] {
        assert!(figure(&html, id).contains("<svg"), "{id}");
    }
}

#[test]
fn large_side_views_are_thinned_and_say_so() {
    let mut data = ReportData::default();
    let mut v = common::heap_view("big", "big heap", 30.0, MAX_SIDE_VIEW_CIRCLES * 2 + 10, 9);
    v.lines.clear();
    data.side_views.push(v);
    let html = render_html(&data);
    let fig = figure(&html, "fig-side-big");
    // Every 3rd of 2·cap + 10 is drawn: ⌈(2·cap + 10)/3⌉ circles, plus the
    // colour bar's rectangles (not circles).
    let drawn = fig.matches("<circle").count();
    assert_eq!(drawn, (MAX_SIDE_VIEW_CIRCLES * 2 + 10).div_ceil(3));
    assert!(fig.contains("(1 in 3 drawn)"));
}

#[test]
fn write_html_creates_the_directory_and_index_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out").join("nested");
    let data = common::partial_report();
    let file = write_html(&out, &data).unwrap();
    assert_eq!(file, out.join("index.html"));
    assert_eq!(std::fs::read_to_string(&file).unwrap(), render_html(&data));
    assert!(!out.join(".index.html.tmp").exists());
    // A directory that cannot be created is named in the error.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let err = write_html(&blocker.join("sub"), &data).unwrap_err();
    assert!(matches!(err, WriteError::CreateDir { .. }));
    assert!(err.to_string().contains("sub"), "{err}");
}

#[test]
fn partly_computed_pair_verification_and_sensitivity_show_their_gaps() {
    let mut data = common::full_report();
    let pair = data.pair.as_mut().unwrap();
    pair.solution = None;
    pair.region95 = None;
    let split = &mut pair.surfaces[1];
    split.coeffs = None;
    split.r2 = None;
    for p in split.points.iter_mut().skip(4) {
        p.y = None;
    }
    data.verification[3].simulated = None;
    data.sensitivity[0].entries[2].deviation_pct = None;
    let html = render_html(&data);

    // The unfitted surface: a note, its done and pending points, and no
    // target contour of its own (the other surface's is still drawn).
    let note = element(&html, "div", "missing-fig-pair-stage2-surface-2-fit").unwrap();
    assert!(note.contains("not computed yet"));
    let text = svg_text(figure(&html, "fig-pair-stage2-surface-2"));
    assert!(text.contains("CCD point not simulated yet"));
    assert!(text.contains("lab-target contour: full-pipe angle of repose"));
    assert!(!text.contains("lab-target contour: split-pipe angle of repose"));
    assert!(!text.contains("calibrated point"));
    assert!(html.contains("<b>no solution yet</b>"));

    let table = element(&html, "table", "verification-table").unwrap();
    assert_eq!(table.matches("not computed").count(), 1);
    let fig = figure(&html, "fig-verification");
    assert!(svg_text(fig).contains("not computed"));
    let fig = figure(&html, "fig-sensitivity-bulk_density");
    assert!(svg_text(fig).contains("deviation: not computed"));
}
