//! Number formatting shared by the commands' text output.


pub(super) fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.4e}")
    } else {
        format!("{}", (v * 1e4).round() / 1e4)
    }
}

pub(super) fn fmt_param(e: &demflow::outputs::Estimate) -> String {
    let mut s = fmt_num(e.value);
    if let Some(u) = e.uncertainty {
        s.push_str(&format!(" ± {}", fmt_num(u)));
    }
    if let Some(r2) = e.r2_first_order {
        s.push_str(&format!("  R² 1st {r2:.4}"));
    }
    if let Some(r2) = e.r2_second_order {
        s.push_str(&format!(" 2nd {r2:.4}"));
    }
    s
}
