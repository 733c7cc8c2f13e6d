//! The wall-shear charts: shear stress versus displacement, and τ versus σ.

use plotters::prelude::*;

use crate::data::WallShear;

use super::colour::colour;
use super::format::{fmt_num, fmt_r2};
use super::frame::{Bounds, svg, xy_chart};
use super::legend::{draw_legend, emptiest_corner, legend_dot, legend_line, segment, window_band};

/// Shear stress versus displacement per normal load, with the averaging
/// window and the window means.
pub(crate) fn shear_series(ws: &WallShear) -> Result<String, String> {
    let mut xb = Bounds::new();
    let mut yb = Bounds::new();
    yb.add(0.0);
    for s in &ws.series {
        s.displacement_mm.iter().for_each(|&v| xb.add(v));
        s.shear_stress_pa.iter().for_each(|&v| yb.add(v));
    }
    let xr = xb.padded(0.03);
    let yr = yb.padded(0.08);
    svg(760, 470, |root| {
        let mut chart = xy_chart(
            root,
            xr.clone(),
            yr.clone(),
            80,
            "liner displacement [mm]",
            "shear stress τ [Pa]",
        )?;
        if let Some(w) = ws.window_mm {
            window_band(
                &mut chart,
                w.lo,
                w.hi,
                &yr,
                format!("averaging window {}–{} mm", fmt_num(w.lo), fmt_num(w.hi)),
            )?;
        }
        for (k, s) in ws.series.iter().enumerate() {
            let c = colour(k);
            let pts: Vec<(f64, f64)> = s
                .displacement_mm
                .iter()
                .zip(&s.shear_stress_pa)
                .map(|(&x, &y)| (x, y))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            let sigma = s
                .normal_stress_pa
                .map(|v| format!(", σ = {} Pa", fmt_num(v)))
                .unwrap_or_default();
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(format!("{}{}", s.label, sigma))
                .legend(legend_line(c, 2));
            if let (Some(m), Some(w)) = (s.mean_shear_pa, ws.window_mm) {
                chart.draw_series(DashedLineSeries::new(
                    [(w.lo, m), (w.hi, m)],
                    6,
                    4,
                    BLACK.stroke_width(2),
                ))?;
            }
        }
        let occupied: Vec<(f64, f64)> = ws
            .series
            .iter()
            .flat_map(|s| {
                s.displacement_mm
                    .iter()
                    .copied()
                    .zip(s.shear_stress_pa.iter().copied())
            })
            .collect();
        let entries = ws.series.len() + 1;
        draw_legend(
            &mut chart,
            emptiest_corner(&xr, &yr, &occupied, entries, 400.0),
        )?;
        Ok(())
    })
}

/// The wall yield locus: τ versus σ with the fitted lines.
pub(crate) fn tau_sigma(ws: &WallShear) -> Result<String, String> {
    let mut xb = Bounds::new();
    let mut yb = Bounds::new();
    xb.add(0.0);
    yb.add(0.0);
    for p in &ws.tau_sigma {
        xb.add(p.sigma_pa);
        yb.add(p.tau_pa);
    }
    let xr = 0.0..xb.padded(0.08).end;
    for f in &ws.fits {
        yb.add(f.intercept + f.slope * xr.end);
    }
    let yr = 0.0..yb.padded(0.08).end;
    let mut groups: Vec<&str> = Vec::new();
    for p in &ws.tau_sigma {
        if !groups.contains(&p.group.as_str()) {
            groups.push(&p.group);
        }
    }
    svg(760, 470, |root| {
        let mut chart = xy_chart(
            root,
            xr.clone(),
            yr.clone(),
            80,
            "normal stress σ [Pa]",
            "shear stress τ [Pa]",
        )?;
        for (k, f) in ws.fits.iter().enumerate() {
            let c = colour(k);
            let phi = f.slope.atan().to_degrees();
            chart
                .draw_series(LineSeries::new(
                    [(0.0, f.intercept), (xr.end, f.intercept + f.slope * xr.end)],
                    c.stroke_width(2),
                ))?
                .label(format!(
                    "{}: τ = {} + {}·σ, φw = {:.1}°, {}",
                    f.label,
                    fmt_num(f.intercept),
                    fmt_num(f.slope),
                    phi,
                    fmt_r2(f.r2)
                ))
                .legend(legend_line(c, 2));
        }
        for (g, name) in groups.iter().enumerate() {
            let c = colour(g);
            let pts: Vec<(f64, f64)> = ws
                .tau_sigma
                .iter()
                .filter(|p| p.group == *name)
                .map(|p| (p.sigma_pa, p.tau_pa))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            if g % 2 == 0 {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 6, c.filled())))?
                    .label(name.to_string())
                    .legend(legend_dot(c, true));
            } else {
                chart
                    .draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 7, c.filled())))?
                    .label(name.to_string())
                    .legend(move |(x, y)| TriangleMarker::new((x + 11, y), 6, c.filled()));
            }
        }
        let mut occupied: Vec<(f64, f64)> = ws
            .tau_sigma
            .iter()
            .map(|p| (p.sigma_pa, p.tau_pa))
            .collect();
        for f in &ws.fits {
            occupied.extend(segment(
                (0.0, f.intercept),
                (xr.end, f.intercept + f.slope * xr.end),
            ));
        }
        let entries = ws.fits.len() + groups.len();
        draw_legend(
            &mut chart,
            emptiest_corner(&xr, &yr, &occupied, entries, 400.0),
        )?;
        Ok(())
    })
}
