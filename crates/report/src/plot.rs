//! The plots, drawn with plotters' SVG backend into strings.
//!
//! Every function returns the `<svg>` element as a string, or a message
//! saying why it could not be drawn (the page then shows the message in
//! place of the plot, and still renders). Inputs are sanitised first:
//! non-finite numbers are dropped and degenerate ranges widened, because
//! plotters cannot draw an empty or NaN axis.

use std::error::Error;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::contour::{Grid, nice_levels};
use crate::data::{
    MassSeries, OneDStage, PairPoint, PairStage, PolyFit, Quantity, Range, Region95, SideView,
    Surface, Target, WallShear,
};

type DynResult<T> = Result<T, Box<dyn Error>>;
type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

const FONT: &str = "sans-serif";
/// plotters divides font sizes by 1.24 in SVG; these give ~13 px and ~15 px.
const LABEL_PX: u32 = 16;
const DESC_PX: u32 = 19;
const SMALL_PX: u32 = 14;

/// A colour-blind-safe palette (Okabe–Ito), in drawing order.
pub(crate) const PALETTE: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
];
const TARGET: RGBColor = RGBColor(200, 30, 30);
const SOLUTION: RGBColor = RGBColor(0, 120, 60);
const MISSING: RGBColor = RGBColor(150, 150, 150);
const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);

fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Runs `f` on a `w × h` SVG canvas and returns the SVG text.
fn svg(w: u32, h: u32, f: impl FnOnce(&Area) -> DynResult<()>) -> Result<String, String> {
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
type XyChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Shades a window (averaging, rate fit) `lo..hi` over the whole height `yr` in pale
/// grey, with `label` in the legend.
fn window_band(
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

/// The x–y chart most plots share: 14 px margin, 52 px under the x axis,
/// `y_label_area` px beside the y axis, numbers through `fmt_num` and the
/// light grid.
fn xy_chart<'a, 'b>(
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
struct Bounds {
    lo: f64,
    hi: f64,
}

impl Bounds {
    fn new() -> Self {
        Bounds {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }
    fn add(&mut self, v: f64) {
        if v.is_finite() {
            self.lo = self.lo.min(v);
            self.hi = self.hi.max(v);
        }
    }
    fn is_empty(&self) -> bool {
        self.lo > self.hi
    }
    /// The range padded by `frac` of its span on each side; a single value
    /// or an empty set still yields a drawable, non-degenerate range.
    fn padded(&self, frac: f64) -> std::ops::Range<f64> {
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

/// `name [unit]`, the axis-label convention of engineering plots.
fn axis_label(q: &Quantity) -> String {
    match q.unit.trim() {
        "" => q.name.clone(),
        u => format!("{} [{}]", q.name, u),
    }
}

/// A number with about four significant digits, for labels.
pub(crate) fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return "–".to_string();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        return format!("{v:.3e}");
    }
    let decimals = if a == 0.0 {
        0
    } else {
        (3 - a.log10().floor() as i32).clamp(0, 6) as usize
    };
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn fmt_r2(r2: Option<f64>) -> String {
    r2.map(|r| format!("R² = {r:.4}"))
        .unwrap_or_else(|| "R² n/a".to_string())
}

fn ordinal(order: usize) -> String {
    match order {
        1 => "1st order".into(),
        2 => "2nd order".into(),
        3 => "3rd order".into(),
        n => format!("{n}th order"),
    }
}

fn legend_line(c: RGBColor, w: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(w))
}

fn legend_box(c: RGBAColor) -> impl Fn((i32, i32)) -> Rectangle<(i32, i32)> {
    move |(x, y)| Rectangle::new([(x, y - 6), (x + 22, y + 6)], c.filled())
}

fn legend_dot(c: RGBColor, filled: bool) -> impl Fn((i32, i32)) -> Circle<(i32, i32), i32> {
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
fn emptiest_corner(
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
fn segment(a: (f64, f64), b: (f64, f64)) -> impl Iterator<Item = (f64, f64)> {
    (0..=40).map(move |k| {
        let t = k as f64 / 40.0;
        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
    })
}

/// What a legend entry's symbol looks like.
#[derive(Clone, Copy)]
enum Mark {
    Line(RGBColor, u32),
    Dashed(RGBColor, u32),
    Patch(RGBAColor),
    Dot(RGBColor, bool),
    Cross,
}

/// A legend drawn in its own panel beside or below the plot (for plots
/// whose every corner holds data), `columns` entries a row, labels wrapped
/// at `wrap` characters.
fn panel_legend(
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
fn panel_legend_height(entries: &[(Mark, String)], columns: usize, wrap: usize) -> u32 {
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
fn wrap_words(label: &str, wrap: usize) -> Vec<String> {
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

fn draw_mark(area: &Area, mark: Mark, x0: i32, y: i32) -> DynResult<()> {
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

fn draw_legend<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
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

fn text_style(px: u32, c: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle {
        font: (FONT, px).into_font(),
        color: c.to_backend_color(),
        pos: Pos::new(h, v),
    }
}

/// Samples a polynomial over `[lo, hi]`.
fn poly_points(fit: &PolyFit, lo: f64, hi: f64) -> Vec<(f64, f64)> {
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

/// Marker colour of the points added in round `k` (1-based) of a
/// sequential design: the darker half of viridis, cycling.
fn round_colour(k: usize) -> RGBColor {
    let (r, g, b) = VIRIDIS[(k - 1) % 6];
    RGBColor(r, g, b)
}

/// Nine evenly spaced stops of matplotlib's viridis map, dark to light.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// A pale version of viridis, so that lines and points stay readable on it.
fn pale_viridis(t: f64) -> RGBColor {
    let c = viridis_raw(&VIRIDIS, t);
    let pale = |v: u8| (v as f64 + 0.62 * (255.0 - v as f64)).round() as u8;
    RGBColor(pale(c.0), pale(c.1), pale(c.2))
}

fn viridis(t: f64) -> RGBColor {
    let c = viridis_raw(&VIRIDIS, t);
    RGBColor(c.0, c.1, c.2)
}

fn viridis_raw(stops: &[(u8, u8, u8)], t: f64) -> (u8, u8, u8) {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let f = t * (stops.len() - 1) as f64;
    let i = (f.floor() as usize).min(stops.len() - 2);
    let u = f - i as f64;
    let lerp = |a: u8, b: u8| (a as f64 + u * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (stops[i], stops[i + 1]);
    (lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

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

fn region_polygon(region: &Region95) -> Vec<(f64, f64)> {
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

        let done: Vec<&PairPoint> = surface
            .points
            .iter()
            .filter(|p| p.y.is_some() && p.x1.is_finite() && p.x2.is_finite())
            .collect();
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
fn interpolate(x: &[f64], y: &[f64], x0: f64) -> Option<f64> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_formatted_to_four_significant_digits() {
        assert_eq!(fmt_num(0.4712), "0.4712");
        assert_eq!(fmt_num(23.7), "23.7");
        assert_eq!(fmt_num(1833.0), "1833");
        assert_eq!(fmt_num(0.0), "0");
        assert_eq!(fmt_num(-12.345), "-12.35");
        assert_eq!(fmt_num(1e7), "1.000e7");
        assert_eq!(fmt_num(f64::NAN), "–");
    }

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
