//! The pair-stage chart: contours of each response surface over the design box.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::contour::{Grid, nice_levels};
use crate::data::{PairPoint, PairStage, Range, Region95, Surface, Target};

use super::colour::{MISSING, SOLUTION, colour, pale_viridis, round_colour};
use super::format::{axis_label, fmt_num};
use super::frame::{Bounds, DESC_PX, FONT, LABEL_PX, SMALL_PX, svg, text_style};
use super::legend::{Mark, panel_legend};

/// The box a pair stage is drawn over.
pub(crate) fn pair_box(stage: &PairStage) -> Option<[Range; 2]> {
    let valid = |r: &Range| r.lo.is_finite() && r.hi.is_finite() && r.hi > r.lo;
    if let Some(b) = stage.design_box
        && b.iter().all(valid)
    {
        return Some(b);
    }
    let (mut b1, mut b2) = (Bounds::new(), Bounds::new());
    for s in &stage.surfaces {
        for p in &s.points {
            b1.add(p.x1);
            b2.add(p.x2);
        }
    }
    let r1 = Range {
        lo: b1.lo,
        hi: b1.hi,
    };
    let r2 = Range {
        lo: b2.lo,
        hi: b2.hi,
    };
    (valid(&r1) && valid(&r2)).then_some([r1, r2])
}

pub(super) fn region_polygon(region: &Region95) -> Vec<(f64, f64)> {
    match region {
        Region95::Ellipse {
            centre,
            semi_axes,
            angle_deg,
        } => {
            let (s, c) = angle_deg.to_radians().sin_cos();
            (0..=96)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / 96.0;
                    let (u, v) = (semi_axes[0] * t.cos(), semi_axes[1] * t.sin());
                    (centre.x1 + c * u - s * v, centre.x2 + s * u + c * v)
                })
                .collect()
        }
        Region95::Polygon { points } => {
            let mut v: Vec<(f64, f64)> = points.iter().map(|p| (p.x1, p.x2)).collect();
            if let Some(&f) = v.first() {
                v.push(f);
            }
            v
        }
    }
}

/// Contour plot of surface `k` of the pair stage over the design box, with
/// the CCD points, both lab-target contours, the solution and its 95 %
/// region.
pub(crate) fn contour(stage: &PairStage, k: usize) -> Result<String, String> {
    let surface = &stage.surfaces[k];
    let Some(bx) = pair_box(stage) else {
        return Err("no design box: neither a design box nor two distinct CCD points".into());
    };
    let (r1, r2) = (bx[0], bx[1]);
    let pad1 = 0.06 * (r1.hi - r1.lo);
    let pad2 = 0.06 * (r2.hi - r2.lo);
    let xr = (r1.lo - pad1)..(r1.hi + pad1);
    let yr = (r2.lo - pad2)..(r2.hi + pad2);
    // 48 × 48 cells: smooth enough for quadratic surfaces (the linear
    // interpolation error of marching squares scales with the cell size
    // squared) and small enough for the SVG (~2 300 shaded rectangles).
    let n = 48;
    let sample = |s: &Surface| {
        Grid::sample((r1.lo, r1.hi), (r2.lo, r2.hi), n, n, |a, b| {
            s.eval(a, b).unwrap_or(f64::NAN)
        })
    };
    let grid = surface.coeffs.map(|_| sample(surface));
    let targets: Vec<(usize, Grid, Target)> = stage
        .surfaces
        .iter()
        .enumerate()
        .filter_map(|(j, s)| {
            let t = s.target.clone()?;
            s.coeffs?;
            Some((j, sample(s), t))
        })
        .collect();

    const W: u32 = 1040;
    const PANEL: u32 = 280;
    svg(W, 600, |root| {
        let (main, side) = root.split_horizontally(W - PANEL);
        let mut legend: Vec<(Mark, String)> = Vec::new();
        let mut chart = ChartBuilder::on(&main)
            .margin(14)
            .x_label_area_size(52)
            .y_label_area_size(70)
            .build_cartesian_2d(xr.clone(), yr.clone())?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .x_desc(axis_label(&stage.x1))
            .y_desc(axis_label(&stage.x2))
            .label_style((FONT, LABEL_PX))
            .axis_desc_style((FONT, DESC_PX))
            .disable_mesh()
            .draw()?;

        if let Some(g) = &grid
            && let Some((lo, hi)) = g.min_max()
        {
            let span = (hi - lo).max(1e-300);
            let (dx, dy) = ((r1.hi - r1.lo) / n as f64, (r2.hi - r2.lo) / n as f64);
            // Each cell is coloured by its centre value (mean of corners).
            let mut cells = Vec::with_capacity(n * n);
            for j in 0..n {
                for i in 0..n {
                    let v = 0.25
                        * (g.values[j * (n + 1) + i]
                            + g.values[j * (n + 1) + i + 1]
                            + g.values[(j + 1) * (n + 1) + i]
                            + g.values[(j + 1) * (n + 1) + i + 1]);
                    let x0 = r1.lo + i as f64 * dx;
                    let y0 = r2.lo + j as f64 * dy;
                    cells.push(Rectangle::new(
                        [(x0, y0), (x0 + dx, y0 + dy)],
                        pale_viridis((v - lo) / span).filled(),
                    ));
                }
            }
            chart.draw_series(cells)?;
            let iso = RGBColor(90, 90, 90);
            legend.push((
                Mark::Line(iso, 1),
                format!("iso-lines of {}", axis_label(&surface.response)),
            ));
            for level in nice_levels(lo, hi, 9) {
                let lines = g.iso_line(level);
                for line in &lines {
                    chart
                        .draw_series(LineSeries::new(line.iter().copied(), iso.stroke_width(1)))?;
                }
                // Label each level once, at the middle of its longest line.
                if let Some(longest) = lines.iter().max_by_key(|l| l.len())
                    && longest.len() > 4
                {
                    let p = longest[longest.len() / 2];
                    chart.draw_series(std::iter::once(Text::new(
                        fmt_num(level),
                        p,
                        text_style(SMALL_PX, RGBColor(50, 50, 50), HPos::Center, VPos::Center),
                    )))?;
                }
            }
        }

        // Design box outline (the surfaces are valid only inside it).
        chart.draw_series(std::iter::once(Rectangle::new(
            [(r1.lo, r2.lo), (r1.hi, r2.hi)],
            BLACK.stroke_width(1),
        )))?;
        legend.push((Mark::Line(BLACK, 1), "design box".into()));

        if let Some(region) = &stage.region95 {
            let poly = region_polygon(region);
            chart.draw_series(std::iter::once(Polygon::new(
                poly.clone(),
                SOLUTION.mix(0.22).filled(),
            )))?;
            chart.draw_series(LineSeries::new(poly, SOLUTION.stroke_width(2)))?;
            legend.push((
                Mark::Patch(SOLUTION.mix(0.4)),
                "95 % region of the solution".into(),
            ));
        }

        for (j, g, t) in &targets {
            let c = colour(*j);
            let name = &stage.surfaces[*j].response;
            // This plot's own response is drawn thicker.
            let w = if *j == k { 4 } else { 3 };
            for line in g.iso_line(t.value) {
                chart.draw_series(LineSeries::new(line, c.stroke_width(w)))?;
            }
            legend.push((
                Mark::Line(c, w),
                format!(
                    "lab-target contour: {} = {} {}",
                    name.name,
                    fmt_num(t.value),
                    name.unit
                ),
            ));
            if let Some(u) = t.uncertainty {
                for level in [t.value - u, t.value + u] {
                    for line in g.iso_line(level) {
                        chart.draw_series(DashedLineSeries::new(line, 8, 5, c.stroke_width(2)))?;
                    }
                }
                let what = t
                    .uncertainty_label
                    .clone()
                    .unwrap_or_else(|| format!("± {} {}", fmt_num(u), name.unit));
                legend.push((Mark::Dashed(c, 2), format!("  target band ({what})")));
            }
        }

        let simulated_in = |round: usize| -> Vec<&PairPoint> {
            surface
                .points
                .iter()
                .filter(|p| {
                    p.round == round && p.y.is_some() && p.x1.is_finite() && p.x2.is_finite()
                })
                .collect()
        };
        let done = simulated_in(0);
        if !done.is_empty() {
            chart.draw_series(done.iter().map(|p| {
                EmptyElement::at((p.x1, p.x2))
                    + Circle::new((0, 0), 5, BLACK.filled())
                    + Text::new(
                        fmt_num(p.y.unwrap_or(f64::NAN)),
                        (7, -7),
                        text_style(SMALL_PX, BLACK, HPos::Left, VPos::Bottom),
                    )
            }))?;
            legend.push((
                Mark::Dot(BLACK, true),
                format!("CCD points (simulated {})", surface.response.unit),
            ));
        }
        // Each sequential-design round's points in their own colour, as
        // triangles; a replicate sits on top of the earlier marker.
        let last_round = surface.points.iter().map(|p| p.round).max().unwrap_or(0);
        for k in 1..=last_round {
            let pts = simulated_in(k);
            if pts.is_empty() {
                continue;
            }
            chart.draw_series(pts.iter().map(|p| {
                EmptyElement::at((p.x1, p.x2))
                    + TriangleMarker::new((0, 0), 7, round_colour(k).filled())
            }))?;
            legend.push((
                Mark::Dot(round_colour(k), true),
                format!("round {k}: {} points added", pts.len()),
            ));
        }
        let pending: Vec<&PairPoint> = surface
            .points
            .iter()
            .filter(|p| p.y.is_none() && p.x1.is_finite() && p.x2.is_finite())
            .collect();
        if !pending.is_empty() {
            chart.draw_series(
                pending
                    .iter()
                    .map(|p| Circle::new((p.x1, p.x2), 6, MISSING.stroke_width(2))),
            )?;
            legend.push((
                Mark::Dot(MISSING, false),
                "CCD point not simulated yet".into(),
            ));
        }

        if let Some(s) = stage.solution
            && s.x1.is_finite()
            && s.x2.is_finite()
        {
            chart.draw_series(std::iter::once(
                EmptyElement::at((s.x1, s.x2))
                    + Cross::new((0, 0), 9, BLACK.stroke_width(5))
                    + Cross::new((0, 0), 8, WHITE.stroke_width(2)),
            ))?;
            legend.push((
                Mark::Cross,
                format!(
                    "calibrated point: {} = {}, {} = {}",
                    stage.x1.name,
                    fmt_num(s.x1),
                    stage.x2.name,
                    fmt_num(s.x2)
                ),
            ));
        }
        panel_legend(&side, &legend, 1, 30)?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_polygon_has_the_given_semi_axes_and_angle() {
        let region = Region95::Ellipse {
            centre: crate::data::Point2 { x1: 1.0, x2: 2.0 },
            semi_axes: [0.3, 0.1],
            angle_deg: 90.0,
        };
        let poly = region_polygon(&region);
        // t = 0 is the end of the first semi-axis, rotated by 90°: straight up.
        assert!((poly[0].0 - 1.0).abs() < 1e-12);
        assert!((poly[0].1 - 2.3).abs() < 1e-12);
        let far = poly
            .iter()
            .map(|(x, y)| ((x - 1.0).powi(2) + (y - 2.0).powi(2)).sqrt())
            .fold(0.0, f64::max);
        assert!((far - 0.3).abs() < 1e-12);
    }
}
