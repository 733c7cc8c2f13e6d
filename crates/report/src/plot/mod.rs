//! The plots, drawn with plotters' SVG backend into strings.
//!
//! Every function returns the `<svg>` element as a string, or a message
//! saying why it could not be drawn (the page then shows the message in
//! place of the plot, and still renders). Inputs are sanitised first:
//! non-finite numbers are dropped and degenerate ranges widened, because
//! plotters cannot draw an empty or NaN axis.
//!
//! `frame` holds the canvas and axes, `legend` the legends, `format` the
//! numbers and labels, `colour` the palettes; each chart has a file of its
//! own, re-exported here.

mod bars;
mod colour;
mod format;
mod frame;
mod legend;
mod mass_time;
mod one_d;
mod pair;
mod side_view;
mod wall_shear;

pub(crate) use bars::{BarGroup, hbars};
pub(crate) use colour::PALETTE;
pub(crate) use format::fmt_num;
pub(crate) use mass_time::mass_time;
pub(crate) use one_d::one_d;
pub(crate) use pair::contour;
pub(crate) use side_view::{MAX_CIRCLES, side_view};
pub(crate) use wall_shear::{shear_series, tau_sigma};
