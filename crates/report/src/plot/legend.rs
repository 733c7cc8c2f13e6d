//! Legends: in-chart entries placed in the emptiest corner, panel legends
//! beside a plot, and the labelled window band.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::frame::{Area, DynResult, FONT, SMALL_PX, XyChart, text_style};

/// Shades a window (averaging, rate fit) `lo..hi` over the whole height `yr` in pale
/// grey, with `label` in the legend.
pub(super) fn window_band(
    chart: &mut XyChart<'_, '_>,
    lo: f64,
    hi: f64,
    yr: &std::ops::Range<f64>,
    label: String,
) -> DynResult<()> {
    let c = RGBColor(120, 120, 120).mix(0.15);
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(lo, yr.start), (hi, yr.end)],
            c.filled(),
        )))?
        .label(label)
        .legend(legend_box(c));
    Ok(())
}

pub(super) fn legend_line(c: RGBColor, w: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(w))
}

pub(super) fn legend_box(c: RGBAColor) -> impl Fn((i32, i32)) -> Rectangle<(i32, i32)> {
    move |(x, y)| Rectangle::new([(x, y - 6), (x + 22, y + 6)], c.filled())
}

pub(super) fn legend_dot(
    c: RGBColor,
    filled: bool,
) -> impl Fn((i32, i32)) -> Circle<(i32, i32), i32> {
    move |(x, y)| {
        let style = if filled {
            c.filled()
        } else {
            c.stroke_width(2)
        };
        Circle::new((x + 11, y), 5, style)
    }
}

/// The legend corner that hides the fewest of `pts` (data coordinates).
///
/// A legend of `entries` rows is about 18 px a row and ~45 % of the plot
/// wide; each corner's box of that size is checked.
pub(super) fn emptiest_corner(
    xr: &std::ops::Range<f64>,
    yr: &std::ops::Range<f64>,
    pts: &[(f64, f64)],
    entries: usize,
    plot_h_px: f64,
) -> SeriesLabelPosition {
    let fh = ((entries as f64 * 18.0 + 20.0) / plot_h_px).min(0.95);
    let fw = 0.5;
    let corners = [
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::UpperLeft);
    for (pos, right, upper) in corners {
        let count = pts
            .iter()
            .filter(|(x, y)| {
                let u = (x - xr.start) / (xr.end - xr.start);
                let v = (y - yr.start) / (yr.end - yr.start);
                let in_x = if right { u >= 1.0 - fw } else { u <= fw };
                let in_y = if upper { v >= 1.0 - fh } else { v <= fh };
                in_x && in_y
            })
            .count();
        if count < best.0 {
            best = (count, pos);
        }
    }
    best.1
}

/// A straight segment sampled, for [`emptiest_corner`].
pub(super) fn segment(a: (f64, f64), b: (f64, f64)) -> impl Iterator<Item = (f64, f64)> {
    (0..=40).map(move |k| {
        let t = k as f64 / 40.0;
        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
    })
}

/// What a legend entry's symbol looks like.
#[derive(Clone, Copy)]
pub(super) enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor, u32),
    Patch(RGBAColor),
    Dot(RGBColor, bool),
    Cross,
}

/// A legend drawn in its own panel beside or below the plot (for plots
/// whose every corner holds data), `columns` entries a row, labels wrapped
/// at `wrap` characters.
pub(super) fn panel_legend(
    area: &Area,
    entries: &[(Mark, String)],
    columns: usize,
    wrap: usize,
) -> DynResult<()> {
    let columns = columns.max(1);
    let col_w = area.dim_in_pixel().0 as i32 / columns as i32;
    let mut y = 20;
    for row in entries.chunks(columns) {
        let mut row_lines = 1;
        for (c, (mark, label)) in row.iter().enumerate() {
            let x0 = 8 + c as i32 * col_w;
            draw_mark(area, *mark, x0, y)?;
            let lines = wrap_words(label, wrap);
            for (k, line) in lines.iter().enumerate() {
                area.draw(&Text::new(
                    line.clone(),
                    (x0 + 34, y + 17 * k as i32),
                    text_style(SMALL_PX + 1, BLACK, HPos::Left, VPos::Center),
                ))?;
            }
            row_lines = row_lines.max(lines.len());
        }
        y += 17 * row_lines as i32 + 7;
    }
    Ok(())
}

/// The height in pixels [`panel_legend`] needs.
pub(super) fn panel_legend_height(entries: &[(Mark, String)], columns: usize, wrap: usize) -> u32 {
    let rows: u32 = entries
        .chunks(columns.max(1))
        .map(|row| {
            let lines = row
                .iter()
                .map(|(_, l)| wrap_words(l, wrap).len())
                .max()
                .unwrap_or(1);
            17 * lines as u32 + 7
        })
        .sum();
    rows + 16
}

/// Splits `label` into lines of at most about `wrap` characters at spaces.
pub(super) fn wrap_words(label: &str, wrap: usize) -> Vec<String> {
    let mut lines: Vec<String> = vec![String::new()];
    for word in label.split(' ') {
        let cur = lines.last_mut().expect("never empty");
        if !cur.is_empty() && cur.chars().count() + word.chars().count() > wrap {
            lines.push(word.to_string());
        } else {
            if !cur.is_empty() {
                cur.push(' ');
            }
            cur.push_str(word);
        }
    }
    lines
}

pub(super) fn draw_mark(area: &Area, mark: Mark, x0: i32, y: i32) -> DynResult<()> {
    match mark {
        Mark::Line(c, w) => area.draw(&PathElement::new(
            vec![(x0, y), (x0 + 26, y)],
            c.stroke_width(w),
        ))?,
        Mark::Dashed(c, w) => {
            for k in 0..3 {
                area.draw(&PathElement::new(
                    vec![(x0 + 10 * k, y), (x0 + 10 * k + 6, y)],
                    c.stroke_width(w),
                ))?;
            }
        }
        Mark::Patch(c) => {
            area.draw(&Rectangle::new([(x0, y - 7), (x0 + 26, y + 7)], c.filled()))?
        }
        Mark::Dot(c, filled) => {
            let style = if filled {
                c.filled()
            } else {
                c.stroke_width(2)
            };
            area.draw(&Circle::new((x0 + 13, y), 5, style))?
        }
        Mark::Cross => {
            area.draw(&Cross::new((x0 + 13, y), 7, BLACK.stroke_width(4)))?;
            area.draw(&Cross::new((x0 + 13, y), 6, WHITE.stroke_width(1)))?;
        }
    }
    Ok(())
}

pub(super) fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(pos)
        .label_font((FONT, SMALL_PX))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(170, 170, 170))
        .draw()
}
