//! The canvas and axes every plot draws on: the SVG canvas, the shared x–y
//! chart, fonts, and the bounds that keep an axis drawable.

use std::error::Error;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::colour::{GRID_BOLD, GRID_LIGHT};
use super::format::fmt_num;

pub(super) type DynResult<T> = Result<T, Box<dyn Error>>;
pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

pub(super) const FONT: &str = "sans-serif";
/// plotters divides font sizes by 1.24 in SVG; these give ~13 px and ~15 px.
pub(super) const LABEL_PX: u32 = 16;
pub(super) const DESC_PX: u32 = 19;
pub(super) const SMALL_PX: u32 = 14;

/// Runs `f` on a `w × h` SVG canvas and returns the SVG text.
pub(super) fn svg(
    w: u32,
    h: u32,
    f: impl FnOnce(&Area) -> DynResult<()>,
) -> Result<String, String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let result = root
            .fill(&WHITE)
            .map_err(Box::<dyn Error>::from)
            .and_then(|_| f(&root))
            .and_then(|_| root.present().map_err(Box::<dyn Error>::from));
        result.map_err(|e| format!("plot could not be drawn: {e}"))?;
    }
    Ok(buf)
}

/// The chart `xy_chart` builds: f64 axes on an SVG canvas.
pub(super) type XyChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The x–y chart most plots share: 14 px margin, 52 px under the x axis,
/// `y_label_area` px beside the y axis, numbers through `fmt_num` and the
/// light grid.
pub(super) fn xy_chart<'a, 'b>(
    area: &'a Area<'b>,
    xr: std::ops::Range<f64>,
    yr: std::ops::Range<f64>,
    y_label_area: u32,
    x_desc: &str,
    y_desc: &str,
) -> DynResult<XyChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(area)
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(y_label_area)
        .build_cartesian_2d(xr, yr)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| fmt_num(*v))
        .y_label_formatter(&|v| fmt_num(*v))
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, LABEL_PX))
        .axis_desc_style((FONT, DESC_PX))
        .light_line_style(GRID_LIGHT)
        .bold_line_style(GRID_BOLD)
        .draw()?;
    Ok(chart)
}

/// Running minimum and maximum of the finite values seen.
#[derive(Debug, Clone, Copy)]
pub(super) struct Bounds {
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Bounds {
    pub(super) fn new() -> Self {
        Bounds {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
    pub(super) fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        }
    }
    pub(super) fn is_empty(&self) -> bool {
        self.lo > self.hi
    }
    /// The range padded by `frac` of its span on each side; a single value
    /// or an empty set still yields a drawable, non-degenerate range.
    pub(super) fn padded(&self, frac: f64) -> std::ops::Range<f64> {
        if self.is_empty() {
            return 0.0..1.0;
        }
        let span = self.hi - self.lo;
        if span <= 1e-12 * self.lo.abs().max(self.hi.abs()).max(1e-300) {
            let half = (0.1 * self.lo.abs()).max(1e-9);
            return (self.lo - half)..(self.hi + half);
        }
        (self.lo - frac * span)..(self.hi + frac * span)
    }
}

pub(super) fn text_style(px: u32, c: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, px).into_font(),
        color: c.to_backend_color(),
        pos: Pos::new(h, v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn degenerate_bounds_still_give_a_drawable_range() {
        let mut b = Bounds::new();
        assert_eq!(b.padded(0.1), 0.0..1.0);
        b.add(5.0);
        let r = b.padded(0.1);
        assert!(r.start < 5.0 && r.end > 5.0);
        b.add(f64::NAN);
        assert_eq!(b.padded(0.1), r);
    }
}
