//! Numbers and axis labels as the plots print them.

use crate::data::Quantity;

/// `name [unit]`, the axis-label convention of engineering plots.
pub(super) fn axis_label(q: &Quantity) -> String {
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

pub(super) fn fmt_r2(r2: Option<f64>) -> String {
    r2.map(|r| format!("R² = {r:.4}"))
        .unwrap_or_else(|| "R² n/a".to_string())
}

pub(super) fn ordinal(order: usize) -> String {
    match order {
        1 => "1st order".into(),
        2 => "2nd order".into(),
        3 => "3rd order".into(),
        n => format!("{n}th order"),
    }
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
}
