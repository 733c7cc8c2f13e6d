//! Mass versus time: simulated, lab trace, flow-rate fits.

use plotters::prelude::*;

use crate::data::{MassSeries, Range};

use super::format::fmt_num;
use super::frame::{Bounds, svg, xy_chart};
use super::legend::{draw_legend, emptiest_corner, legend_line, segment, window_band};

/// Mass remaining versus time: simulated, lab trace, and the flow-rate
/// lines (simulated and lab slope) through the simulated curve.
pub(crate) fn mass_time(
    series: &[(&MassSeries, RGBColor)],
    window: Option<Range>,
    rates: &[(String, f64, RGBColor, bool)],
    y_desc: &str,
) -> Result<String, String> {
    let mut xb = Bounds::new();
    let mut yb = Bounds::new();
    yb.add(0.0);
    for (s, _) in series {
        s.time_s.iter().for_each(|&v| xb.add(v));
        s.mass_kg.iter().for_each(|&v| yb.add(v));
    }
    let xr = xb.padded(0.03);
    let yr = yb.padded(0.06);
    // Rate lines start on the first (simulated) curve at the window start.
    let anchor = series.first().and_then(|(s, _)| {
        let t0 = window.map(|w| w.lo).unwrap_or(*s.time_s.first()?);
        interpolate(&s.time_s, &s.mass_kg, t0).map(|m| (t0, m))
    });
    svg(760, 470, |root| {
        let mut chart = xy_chart(root, xr.clone(), yr.clone(), 74, "time [s]", y_desc)?;
        if let Some(w) = window {
            window_band(
                &mut chart,
                w.lo,
                w.hi,
                &yr,
                format!("rate fit window {}–{} s", fmt_num(w.lo), fmt_num(w.hi)),
            )?;
        }
        for (s, c) in series {
            let pts: Vec<(f64, f64)> = s
                .time_s
                .iter()
                .zip(&s.mass_kg)
                .map(|(&x, &y)| (x, y))
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                .label(s.label.clone())
                .legend(legend_line(*c, 2));
        }
        let mut occupied: Vec<(f64, f64)> = series
            .iter()
            .flat_map(|(s, _)| s.time_s.iter().copied().zip(s.mass_kg.iter().copied()))
            .collect();
        if let Some((t0, m0)) = anchor {
            for (label, rate, c, dashed) in rates {
                if !(rate.is_finite() && *rate > 0.0) {
                    continue;
                }
                // Down to empty or the end of the axis, whichever is first.
                let t1 = (t0 + m0 / rate).min(xr.end);
                let pts = [(t0, m0), (t1, m0 - rate * (t1 - t0))];
                let anno = if *dashed {
                    chart.draw_series(DashedLineSeries::new(pts, 9, 6, c.stroke_width(2)))?
                } else {
                    chart.draw_series(LineSeries::new(pts, c.stroke_width(2)))?
                };
                anno.label(label.clone()).legend(legend_line(*c, 2));
                occupied.extend(segment(pts[0], pts[1]));
            }
        }
        let entries = series.len() + rates.len() + 1;
        draw_legend(
            &mut chart,
            emptiest_corner(&xr, &yr, &occupied, entries, 400.0),
        )?;
        Ok(())
    })
}

/// Linear interpolation of `y(x)` at `x0` (x ascending).
pub(super) fn interpolate(x: &[f64], y: &[f64], x0: f64) -> Option<f64> {
    let n = x.len().min(y.len());
    if n == 0 {
        return None;
    }
    if x0 <= x[0] {
        return Some(y[0]);
    }
    for k in 1..n {
        if x0 <= x[k] {
            let t = (x0 - x[k - 1]) / (x[k] - x[k - 1]);
            return Some(y[k - 1] + t * (y[k] - y[k - 1]));
        }
    }
    Some(y[n - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_between_samples_and_clamped_outside() {
        let x = [0.0, 1.0, 2.0];
        let y = [10.0, 8.0, 4.0];
        assert_eq!(interpolate(&x, &y, 0.5), Some(9.0));
        assert_eq!(interpolate(&x, &y, 1.5), Some(6.0));
        assert_eq!(interpolate(&x, &y, -1.0), Some(10.0));
        assert_eq!(interpolate(&x, &y, 3.0), Some(4.0));
        assert_eq!(interpolate(&[], &[], 3.0), None);
    }
}
