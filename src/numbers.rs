//! Numbers as the messages print them (plan reasons, stop reasons, round
//! texts). A leaf module: the fit nodes and the fixed-point rounds both
//! format through it without importing each other.

/// Four significant digits, for reasons and stop messages.
pub(crate) fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let decimals = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.decimals$}")
}
