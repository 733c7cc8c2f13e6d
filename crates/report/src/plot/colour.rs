//! The plots' colours: the Okabe–Ito palette, the target/solution/missing
//! accents, and viridis for contour fills and sequential-design rounds.

use plotters::prelude::*;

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
pub(super) const TARGET: RGBColor = RGBColor(200, 30, 30);
pub(super) const SOLUTION: RGBColor = RGBColor(0, 120, 60);
pub(super) const MISSING: RGBColor = RGBColor(150, 150, 150);
pub(super) const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);
pub(super) const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);

pub(super) fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// Marker colour of the points added in round `k` (1-based) of a
/// sequential design: the darker half of viridis, cycling.
pub(super) fn round_colour(k: usize) -> RGBColor {
    let (r, g, b) = VIRIDIS[(k - 1) % 6];
    RGBColor(r, g, b)
}

/// Nine evenly spaced stops of matplotlib's viridis map, dark to light.
pub(super) const VIRIDIS: [(u8, u8, u8); 9] = [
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
pub(super) fn pale_viridis(t: f64) -> RGBColor {
    let c = viridis_raw(&VIRIDIS, t);
    let pale = |v: u8| (v as f64 + 0.62 * (255.0 - v as f64)).round() as u8;
    RGBColor(pale(c.0), pale(c.1), pale(c.2))
}

pub(super) fn viridis(t: f64) -> RGBColor {
    let c = viridis_raw(&VIRIDIS, t);
    RGBColor(c.0, c.1, c.2)
}

pub(super) fn viridis_raw(stops: &[(u8, u8, u8)], t: f64) -> (u8, u8, u8) {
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
