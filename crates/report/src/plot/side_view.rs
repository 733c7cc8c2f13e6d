//! Side views of a rig's particles as circles.

use plotters::prelude::*;

use crate::data::SideView;

use super::colour::{GRID_BOLD, GRID_LIGHT, TARGET, viridis};
use super::format::{axis_label, fmt_num};
use super::frame::{Bounds, DESC_PX, FONT, LABEL_PX, SMALL_PX, svg};
use super::legend::{draw_legend, emptiest_corner, legend_line, segment};

/// The most circles a side view draws; beyond it every k-th is drawn.
/// An SVG circle costs ~80 bytes, so this caps a view at ~2 MB.
pub(crate) const MAX_CIRCLES: usize = 25_000;

/// Side view of a particle state: circles coloured by value on equal axes,
/// a colour bar, and the fitted lines.
pub(crate) fn side_view(view: &SideView) -> Result<String, String> {
    let circles: Vec<&crate::data::Circle> = view
        .circles
        .iter()
        .filter(|c| c.x.is_finite() && c.z.is_finite() && c.r.is_finite() && c.r >= 0.0)
        .collect();
    let stride = circles.len().div_ceil(MAX_CIRCLES).max(1);
    let mut xb = Bounds::new();
    let mut zb = Bounds::new();
    let mut vb = Bounds::new();
    for c in &circles {
        xb.add(c.x - c.r);
        xb.add(c.x + c.r);
        zb.add(c.z - c.r);
        zb.add(c.z + c.r);
        vb.add(c.value);
    }
    for p in view
        .lines
        .iter()
        .flat_map(|l| [l.from, l.to])
        .chain(view.walls.iter().flatten().copied())
    {
        xb.add(p[0]);
        zb.add(p[1]);
    }
    let mut xr = xb.padded(0.04);
    let mut zr = zb.padded(0.06);
    let (vlo, vhi) = if vb.is_empty() {
        (0.0, 1.0)
    } else if vb.hi > vb.lo {
        (vb.lo, vb.hi)
    } else {
        (vb.lo - 0.5, vb.lo + 0.5)
    };

    // Equal scales on both axes, or circles and repose angles distort: fix
    // the plotting area, then widen whichever range is too short for it.
    const W: u32 = 820;
    const BAR: u32 = 110;
    const MARGIN: u32 = 14;
    const XL: u32 = 52;
    const YL: u32 = 70;
    let plot_w = (W - BAR - 2 * MARGIN - YL) as f64;
    let data_aspect = (zr.end - zr.start) / (xr.end - xr.start);
    let plot_h = (plot_w * data_aspect).clamp(200.0, 640.0);
    let h = plot_h as u32 + 2 * MARGIN + XL;
    let want = plot_h / plot_w;
    if data_aspect < want {
        // Extra height goes on top: the ground stays at the bottom.
        let extra = want * (xr.end - xr.start) - (zr.end - zr.start);
        zr = zr.start..(zr.end + extra);
    } else {
        let extra = ((zr.end - zr.start) / want - (xr.end - xr.start)) / 2.0;
        xr = (xr.start - extra)..(xr.end + extra);
    }
    let unit = if view.length_unit.is_empty() {
        String::new()
    } else {
        format!(" [{}]", view.length_unit)
    };

    svg(W, h, |root| {
        let (main, bar) = root.split_horizontally(W - BAR);
        let mut chart = ChartBuilder::on(&main)
            .margin(MARGIN)
            .x_label_area_size(XL)
            .y_label_area_size(YL)
            .build_cartesian_2d(xr.clone(), zr.clone())?;
        chart
            .configure_mesh()
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .x_desc(format!("x{unit}"))
            .y_desc(format!("height z{unit}"))
            .label_style((FONT, LABEL_PX))
            .axis_desc_style((FONT, DESC_PX))
            .light_line_style(GRID_LIGHT)
            .bold_line_style(GRID_BOLD)
            .draw()?;
        let px_per_unit = {
            let (a, _) = chart.backend_coord(&(xr.start, zr.start));
            let (b, _) = chart.backend_coord(&(xr.end, zr.start));
            (b - a) as f64 / (xr.end - xr.start)
        };
        chart.draw_series(circles.iter().step_by(stride).map(|c| {
            let r = ((c.r * px_per_unit).round() as i32).max(1);
            Circle::new(
                (c.x, c.z),
                r,
                viridis((c.value - vlo) / (vhi - vlo)).filled(),
            )
        }))?;
        for wall in &view.walls {
            chart.draw_series(LineSeries::new(
                wall.iter().map(|p| (p[0], p[1])),
                RGBColor(60, 60, 60).stroke_width(2),
            ))?;
        }
        for (k, l) in view.lines.iter().enumerate() {
            let c = [TARGET, BLACK, RGBColor(213, 94, 0)][k % 3];
            chart
                .draw_series(LineSeries::new(
                    [(l.from[0], l.from[1]), (l.to[0], l.to[1])],
                    c.stroke_width(3),
                ))?
                .label(l.label.clone())
                .legend(legend_line(c, 3));
        }
        if !view.lines.is_empty() {
            let mut occupied: Vec<(f64, f64)> = circles.iter().map(|c| (c.x, c.z)).collect();
            for l in &view.lines {
                occupied.extend(segment((l.from[0], l.from[1]), (l.to[0], l.to[1])));
            }
            let pos = emptiest_corner(&xr, &zr, &occupied, view.lines.len(), plot_h);
            draw_legend(&mut chart, pos)?;
        }

        // Colour bar.
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(MARGIN)
            .margin_bottom(MARGIN + XL)
            .margin_right(10)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..1.0, vlo..vhi)?;
        cb.configure_mesh()
            .y_label_formatter(&|v| fmt_num(*v))
            .disable_x_axis()
            .disable_mesh()
            .y_desc(axis_label(&view.colour_by))
            .label_style((FONT, SMALL_PX))
            .axis_desc_style((FONT, LABEL_PX))
            .draw()?;
        let steps = 64;
        cb.draw_series((0..steps).map(|k| {
            let a = vlo + (vhi - vlo) * k as f64 / steps as f64;
            let b = vlo + (vhi - vlo) * (k + 1) as f64 / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                viridis((k as f64 + 0.5) / steps as f64).filled(),
            )
        }))?;
        Ok(())
    })
}
