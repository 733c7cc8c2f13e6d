//! The 1-D stage chart: response versus parameter.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::data::{OneDStage, PolyFit};

use super::colour::{MISSING, SOLUTION, TARGET, colour, round_colour};
use super::format::{axis_label, fmt_num, fmt_r2, ordinal};
use super::frame::{Bounds, SMALL_PX, svg, text_style, xy_chart};
use super::legend::{Mark, panel_legend, panel_legend_height};

/// Samples a polynomial over `[lo, hi]`.
pub(super) fn poly_points(fit: &PolyFit, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let n = 120;
    (0..=n)
        .map(|k| lo + (hi - lo) * k as f64 / n as f64)
        .map(|x| (x, fit.eval(x)))
        .filter(|(_, y)| y.is_finite())
        .collect()
}

/// Response versus parameter for one 1-D stage: points, fits, target band,
/// solution with its 95 % interval and projection, design range.
pub(crate) fn one_d(stage: &OneDStage) -> Result<String, String> {
    let mut xb = Bounds::new();
    let mut yb = Bounds::new();
    for p in &stage.points {
        xb.add(p.x);
        if let Some(y) = p.y {
            yb.add(y);
        }
    }
    if let Some(r) = stage.design_range {
        xb.add(r.lo);
        xb.add(r.hi);
    }
    if let Some(s) = stage.solution {
        xb.add(s.x);
        for v in [s.lo95, s.hi95].into_iter().flatten() {
            xb.add(v);
        }
    }
    let fit_range = stage
        .design_range
        .map(|r| (r.lo, r.hi))
        .filter(|(a, b)| a.is_finite() && b.is_finite() && b > a)
        .unwrap_or((xb.lo, xb.hi));
    let fits: Vec<&PolyFit> = stage.fits.iter().filter(|f| !f.coeffs.is_empty()).collect();
    if xb.lo < xb.hi {
        for f in &fits {
            for (_, y) in poly_points(f, fit_range.0, fit_range.1) {
                yb.add(y);
            }
        }
    }
    if let Some(t) = &stage.target {
        yb.add(t.value);
        if let Some(u) = t.uncertainty {
            yb.add(t.value - u);
            yb.add(t.value + u);
        }
    }
    let xr = xb.padded(0.08);
    let yr = yb.padded(0.12);

    let simulated_in = |round: usize| -> Vec<(f64, f64)> {
        stage
            .points
            .iter()
            .filter(|p| p.round == round)
            .filter_map(|p| p.y.map(|y| (p.x, y)))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect()
    };
    let simulated = simulated_in(0);
    let last_round = stage.points.iter().map(|p| p.round).max().unwrap_or(0);
    let missing: Vec<f64> = stage
        .points
        .iter()
        .filter(|p| p.y.is_none() && p.x.is_finite())
        .map(|p| p.x)
        .collect();

    // The legend goes below the plot, two entries a row: a 1-D plot has
    // data in every corner (points, target line, fit ends).
    let mut legend: Vec<(Mark, String)> = Vec::new();
    let shade = RGBColor(120, 120, 120).mix(0.13);
    if let Some(r) = stage.design_range {
        legend.push((
            Mark::Patch(shade),
            format!(
                "outside design range [{}, {}]",
                fmt_num(r.lo),
                fmt_num(r.hi)
            ),
        ));
    }
    let interval = stage.solution.and_then(|s| Some((s.lo95?, s.hi95?)));
    if let Some((lo, hi)) = interval {
        legend.push((
            Mark::Patch(SOLUTION.mix(0.16)),
            format!(
                "95 % interval of the calibrated value: [{}, {}]",
                fmt_num(lo),
                fmt_num(hi)
            ),
        ));
    }
    if let Some(t) = &stage.target {
        legend.push((
            Mark::Line(TARGET, 2),
            format!("lab target {} {}", fmt_num(t.value), stage.response.unit),
        ));
        if let Some(u) = t.uncertainty {
            let what = t
                .uncertainty_label
                .clone()
                .unwrap_or_else(|| format!("± {}", fmt_num(u)));
            legend.push((
                Mark::Patch(TARGET.mix(0.14)),
                format!("target uncertainty ({what})"),
            ));
        }
    }
    for (k, f) in fits.iter().enumerate() {
        let chosen = stage.chosen_order == Some(f.order);
        let label = format!(
            "{} fit, {}{}",
            ordinal(f.order),
            fmt_r2(f.r2),
            if chosen { " (used)" } else { "" }
        );
        let mark = if chosen {
            Mark::Line(colour(k), 3)
        } else {
            Mark::Dashed(colour(k), 2)
        };
        legend.push((mark, label));
    }
    if !simulated.is_empty() {
        legend.push((Mark::Dot(BLACK, true), "simulated design points".into()));
    }
    for k in 1..=last_round {
        let n = simulated_in(k).len();
        if n > 0 {
            legend.push((
                Mark::Dot(round_colour(k), true),
                format!("round {k}: {n} points added"),
            ));
        }
    }
    if !missing.is_empty() {
        legend.push((
            Mark::Dot(MISSING, false),
            "design point not simulated yet".into(),
        ));
    }
    if let Some(s) = stage.solution
        && s.x.is_finite()
    {
        legend.push((
            Mark::Dot(SOLUTION, true),
            format!("solution {} = {}", stage.parameter.name, fmt_num(s.x)),
        ));
    }
    const PLOT_H: u32 = 450;
    let legend_h = panel_legend_height(&legend, 2, 46);

    svg(760, PLOT_H + legend_h, |root| {
        let (top, bottom) = root.split_vertically(PLOT_H);
        let mut chart = xy_chart(
            &top,
            xr.clone(),
            yr.clone(),
            74,
            &axis_label(&stage.parameter),
            &axis_label(&stage.response),
        )?;

        // Outside the design range the fit is not valid: grey it out.
        if let Some(r) = stage.design_range {
            for (a, b) in [(xr.start, r.lo), (r.hi, xr.end)] {
                if b > a {
                    chart.draw_series(std::iter::once(Rectangle::new(
                        [(a, yr.start), (b, yr.end)],
                        shade.filled(),
                    )))?;
                }
            }
        }
        if let Some((lo, hi)) = interval {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(lo, yr.start), (hi, yr.end)],
                SOLUTION.mix(0.16).filled(),
            )))?;
        }
        if let Some(t) = &stage.target {
            if let Some(u) = t.uncertainty {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(xr.start, t.value - u), (xr.end, t.value + u)],
                    TARGET.mix(0.14).filled(),
                )))?;
            }
            chart.draw_series(LineSeries::new(
                [(xr.start, t.value), (xr.end, t.value)],
                TARGET.stroke_width(2),
            ))?;
        }
        for (k, f) in fits.iter().enumerate() {
            let chosen = stage.chosen_order == Some(f.order);
            let pts = poly_points(f, fit_range.0, fit_range.1);
            if chosen {
                chart.draw_series(LineSeries::new(pts, colour(k).stroke_width(3)))?;
            } else {
                chart.draw_series(DashedLineSeries::new(pts, 10, 6, colour(k).stroke_width(2)))?;
            }
        }
        chart.draw_series(simulated.iter().map(|&p| Circle::new(p, 5, BLACK.filled())))?;
        // Each round's points in their own colour, as triangles; a point
        // replicated in a round sits on top of the earlier marker.
        for k in 1..=last_round {
            chart.draw_series(
                simulated_in(k)
                    .into_iter()
                    .map(|p| TriangleMarker::new(p, 6, round_colour(k).filled())),
            )?;
        }
        let missing_y = yr.start + 0.04 * (yr.end - yr.start);
        chart.draw_series(
            missing
                .iter()
                .map(|&x| Circle::new((x, missing_y), 6, MISSING.stroke_width(2))),
        )?;

        if let Some(s) = stage.solution
            && s.x.is_finite()
        {
            // The solved point sits on the target line; its projection on
            // the parameter axis is the calibrated value.
            let y_at = stage
                .target
                .as_ref()
                .map(|t| t.value)
                .or_else(|| {
                    fits.iter()
                        .find(|f| Some(f.order) == stage.chosen_order)
                        .map(|f| f.eval(s.x))
                })
                .unwrap_or(yr.start);
            chart.draw_series(DashedLineSeries::new(
                [(s.x, y_at), (s.x, yr.start)],
                7,
                5,
                SOLUTION.stroke_width(2),
            ))?;
            chart.draw_series(std::iter::once(
                EmptyElement::at((s.x, y_at))
                    + Circle::new((0, 0), 8, SOLUTION.filled())
                    + Circle::new((0, 0), 8, BLACK.stroke_width(1)),
            ))?;
            chart.draw_series(std::iter::once(
                EmptyElement::at((s.x, yr.start))
                    + Text::new(
                        fmt_num(s.x),
                        (4, -4),
                        text_style(SMALL_PX, SOLUTION, HPos::Left, VPos::Bottom),
                    ),
            ))?;
        }
        panel_legend(&bottom, &legend, 2, 46)?;
        Ok(())
    })
}
