//! Horizontal grouped bar charts (verification, sensitivity, validation).

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::colour::{GRID_BOLD, GRID_LIGHT, MISSING};
use super::format::fmt_num;
use super::frame::{Bounds, DESC_PX, FONT, LABEL_PX, SMALL_PX, svg, text_style};
use super::legend::{draw_legend, legend_box};

/// One group of horizontal bars: a value per category, optionally with a
/// band `±band` drawn behind the bar around zero (or around the value when
/// `band_around_value`).
pub(crate) struct BarGroup {
    pub name: String,
    pub colour: RGBColor,
    pub values: Vec<Option<f64>>,
    pub band: Vec<Option<f64>>,
    pub band_around_value: bool,
    pub band_name: Option<String>,
}

/// Horizontal grouped bar chart; categories top to bottom, missing values
/// marked "not computed".
pub(crate) fn hbars(
    categories: &[String],
    groups: &[BarGroup],
    x_desc: &str,
    include_zero: bool,
    value_fmt: &dyn Fn(f64) -> String,
) -> Result<String, String> {
    let mut xb = Bounds::new();
    if include_zero {
        xb.add(0.0);
    }
    for g in groups {
        for (k, v) in g.values.iter().enumerate() {
            if let Some(v) = v {
                xb.add(*v);
                let centre = if g.band_around_value { *v } else { 0.0 };
                if let Some(Some(b)) = g.band.get(k) {
                    xb.add(centre - b);
                    xb.add(centre + b);
                }
            }
        }
    }
    let mut xr = xb.padded(0.1);
    // Bars grow from zero: when all are on one side, the axis starts there.
    if include_zero && !xb.is_empty() {
        if xb.lo >= 0.0 {
            xr.start = 0.0;
        } else if xb.hi <= 0.0 {
            xr.end = 0.0;
        }
    }
    let n = categories.len().max(1);
    let longest = categories
        .iter()
        .map(|c| c.chars().count())
        .max()
        .unwrap_or(4);
    let label_area = (longest as u32 * 8 + 16).clamp(80, 320);
    let row_px = 22 + 16 * groups.len() as u32;
    // The legend gets its own strip below the last category so that it
    // never hides a bar.
    let legend_entries = if groups.len() > 1 { groups.len() } else { 0 }
        + groups.iter().filter(|g| g.band_name.is_some()).count();
    let legend_px = if legend_entries > 0 {
        legend_entries as u32 * 18 + 24
    } else {
        0
    };
    let y_lo = -(legend_px as f64) / row_px as f64;
    let h = (n as u32 * row_px + legend_px + 110).max(200);
    let ng = groups.len().max(1) as f64;
    svg(760, h, |root| {
        let mut chart = ChartBuilder::on(root)
            .margin(14)
            .x_label_area_size(52)
            .y_label_area_size(label_area)
            .build_cartesian_2d(xr.clone(), y_lo..n as f64)?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .x_desc(x_desc)
            .y_labels(0)
            .label_style((FONT, LABEL_PX))
            .axis_desc_style((FONT, DESC_PX))
            .disable_y_mesh()
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID_BOLD)
            .draw()?;
        // Category i occupies y ∈ [n-1-i, n-i] so that the first is on top.
        let slot = |i: usize, g: usize| {
            let top = (n - i) as f64 - 0.15;
            let h = 0.7 / ng;
            (top - (g as f64 + 1.0) * h, top - g as f64 * h)
        };
        for (gi, g) in groups.iter().enumerate() {
            let mut band_labelled = false;
            for (i, v) in g.values.iter().enumerate().take(n) {
                let (y0, y1) = slot(i, gi);
                if let (Some(Some(b)), Some(v)) = (g.band.get(i), v) {
                    let c = if g.band_around_value { *v } else { 0.0 };
                    let shade = RGBColor(110, 110, 110).mix(0.25);
                    let anno = chart.draw_series(std::iter::once(Rectangle::new(
                        [(c - b, y0 - 0.06), (c + b, y1 + 0.06)],
                        shade.filled(),
                    )))?;
                    if !band_labelled && let Some(bn) = &g.band_name {
                        anno.label(bn.clone()).legend(legend_box(shade));
                        band_labelled = true;
                    }
                }
            }
            let mut labelled = false;
            for (i, v) in g.values.iter().enumerate().take(n) {
                let (y0, y1) = slot(i, gi);
                match v {
                    Some(v) if v.is_finite() => {
                        let anno = chart.draw_series(std::iter::once(Rectangle::new(
                            [(0f64.max(xr.start), y0), (*v, y1)],
                            g.colour.mix(0.85).filled(),
                        )))?;
                        if !labelled && groups.len() > 1 {
                            anno.label(g.name.clone())
                                .legend(legend_box(g.colour.mix(0.85)));
                            labelled = true;
                        }
                        let (hpos, dx) = if *v >= 0.0 {
                            (HPos::Left, 4)
                        } else {
                            (HPos::Right, -4)
                        };
                        chart.draw_series(std::iter::once(
                            EmptyElement::at((*v, 0.5 * (y0 + y1)))
                                + Text::new(
                                    value_fmt(*v),
                                    (dx, 0),
                                    text_style(SMALL_PX, BLACK, hpos, VPos::Center),
                                ),
                        ))?;
                    }
                    _ => {
                        chart.draw_series(std::iter::once(
                            EmptyElement::at((0f64.max(xr.start), 0.5 * (y0 + y1)))
                                + Text::new(
                                    format!("{}: not computed", g.name),
                                    (4, 0),
                                    text_style(SMALL_PX, MISSING, HPos::Left, VPos::Center),
                                ),
                        ))?;
                    }
                }
            }
        }
        if xr.start < 0.0 && xr.end > 0.0 {
            chart.draw_series(LineSeries::new(
                [(0.0, y_lo), (0.0, n as f64)],
                BLACK.stroke_width(1),
            ))?;
        }
        // Category labels, right-aligned in the left label area.
        let style = text_style(LABEL_PX, BLACK, HPos::Right, VPos::Center);
        for (i, c) in categories.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(xr.start, (n - i) as f64 - 0.5));
            root.draw(&Text::new(c.clone(), (px - 8, py), style.clone()))?;
        }
        if legend_entries > 0 {
            draw_legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        }
        Ok(())
    })
}
