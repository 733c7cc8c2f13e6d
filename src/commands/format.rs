//! Number formatting shared by the commands' text output.

use serde_json::Value;

pub(super) fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e5 || v.abs() < 1e-3 {
        format!("{v:.4e}")
    } else {
        format!("{}", (v * 1e4).round() / 1e4)
    }
}

pub(super) fn fmt_param(v: &Value) -> String {
    let mut s = v
        .get("value")
        .and_then(Value::as_f64)
        .map(fmt_num)
        .unwrap_or_else(|| "?".into());
    if let Some(u) = v.get("uncertainty").and_then(Value::as_f64) {
        s.push_str(&format!(" ± {}", fmt_num(u)));
    }
    if let Some(r2) = v.get("r2_first_order").and_then(Value::as_f64) {
        s.push_str(&format!("  R² 1st {r2:.4}"));
    }
    if let Some(r2) = v.get("r2_second_order").and_then(Value::as_f64) {
        s.push_str(&format!(" 2nd {r2:.4}"));
    }
    s
}
