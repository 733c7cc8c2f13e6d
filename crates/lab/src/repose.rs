//! Angles of repose published as mean / min / max / replicate count.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::json;

use crate::LabError;
use crate::input::LabInput;
use crate::measured::{Measured, Overrides, Processed};
use crate::table::{Table, check_angle};

/// d2(n): expected range of n independent standard-normal draws, so that
/// range / d2(n) is an unbiased estimate of σ (standard SPC table,
/// e.g. ASTM E2587 / Montgomery, *Introduction to Statistical Quality
/// Control*, Appendix VI). Index 0 is n = 2.
const D2: [f64; 24] = [
    1.128, 1.693, 2.059, 2.326, 2.534, 2.704, 2.847, 2.970, 3.078, 3.173, 3.258, 3.336, 3.407,
    3.472, 3.532, 3.588, 3.640, 3.689, 3.735, 3.778, 3.819, 3.858, 3.895, 3.931,
];

/// d2 for `n` replicates (n ≥ 2). Beyond the table (n > 25) the last entry
/// is used: d2 grows with n, so this overestimates σ, the safe direction.
pub(crate) fn d2(n: usize) -> f64 {
    assert!(n >= 2, "d2 is defined for n >= 2");
    D2[(n - 2).min(D2.len() - 1)]
}

/// Scatter of the replicates estimated from the published range.
///
/// Returns (std, estimated min, estimated max, notes). A missing bound is
/// mirrored about the mean (exact for two replicates, whose mean is the
/// midpoint of the range; an assumption of symmetry for more).
fn scatter_from_range(
    mean: f64,
    min: Option<f64>,
    max: Option<f64>,
    n: usize,
) -> (f64, f64, f64, Vec<String>) {
    let mut notes = Vec::new();
    let (lo, hi) = match (min, max) {
        (Some(lo), Some(hi)) => (lo, hi),
        (None, Some(hi)) => {
            notes.push(format!(
                "min_deg missing: taken as 2*mean - max = {} by symmetry{}",
                2.0 * mean - hi,
                if n == 2 {
                    " (exact for 2 replicates)"
                } else {
                    " (assumed)"
                }
            ));
            (2.0 * mean - hi, hi)
        }
        (Some(lo), None) => {
            notes.push(format!(
                "max_deg missing: taken as 2*mean - min = {} by symmetry{}",
                2.0 * mean - lo,
                if n == 2 {
                    " (exact for 2 replicates)"
                } else {
                    " (assumed)"
                }
            ));
            (lo, 2.0 * mean - lo)
        }
        (None, None) => {
            notes.push(
                "min_deg and max_deg missing: replicate scatter unknown, std and standard error \
                 set to 0, uncertainty is the reading error alone"
                    .to_owned(),
            );
            return (0.0, mean, mean, notes);
        }
    };
    if n < 2 {
        notes.push("one replicate: no scatter estimate, std set to 0".to_owned());
        return (0.0, lo, hi, notes);
    }
    let std = (hi - lo) / d2(n);
    notes.push(format!(
        "std estimated from the published range as (max - min)/d2(n) = {}/{} (n = {n})",
        hi - lo,
        d2(n)
    ));
    if hi == lo {
        notes.push(
            "published range is 0: replicate scatter below the reading resolution, \
             uncertainty is the reading error alone"
                .to_owned(),
        );
    }
    (std, lo, hi, notes)
}

pub(crate) fn repose_angle(
    base: &LabInput,
    file: &Path,
    test: &str,
    condition: &str,
    material: Option<&str>,
    o: Overrides,
) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let ct = t.col("test")?;
    let cc = t.col("condition")?;
    let cmat = t.col("material")?;
    let cmean = t.col("mean_deg")?;
    let cmin = t.col("min_deg")?;
    let cmax = t.col("max_deg")?;
    let cn = t.col("replicates")?;
    let cr = t.opt_col("reading_error_deg");

    let rows: Vec<_> = t
        .rows
        .iter()
        .filter(|r| {
            r.cells[ct] == test
                && r.cells[cc] == condition
                && material.is_none_or(|m| r.cells[cmat] == m)
        })
        .collect();
    let mut selector = format!("test = {test:?}, condition = {condition:?}");
    if let Some(m) = material {
        selector.push_str(&format!(", material = {m:?}"));
    }
    let row = match rows.as_slice() {
        [] => {
            return Err(LabError::NoRowsSelected {
                path: t.path.clone(),
                selector,
                present: t
                    .distinct(&[ct, cmat, cc])
                    .into_iter()
                    .map(|v| format!("test/material/condition {v}"))
                    .collect(),
            });
        }
        [row] => *row,
        many => {
            return Err(LabError::AmbiguousSelection {
                path: t.path.clone(),
                selector,
                lines: many.iter().map(|r| r.line).collect(),
            });
        }
    };

    let mean = t.num(row, cmean, "the mean angle in degrees")?;
    check_angle(&t, row, cmean, mean)?;
    let min = t.opt_num(
        row,
        cmin,
        "the smallest replicate angle in degrees, or empty if not published",
    )?;
    let max = t.opt_num(
        row,
        cmax,
        "the largest replicate angle in degrees, or empty if not published",
    )?;
    for (c, v) in [(cmin, min), (cmax, max)] {
        if let Some(v) = v {
            check_angle(&t, row, c, v)?;
        }
    }
    if min.is_some_and(|lo| lo > mean) || max.is_some_and(|hi| hi < mean) {
        return Err(t.unphysical(
            row,
            format!("need min <= mean <= max, got min {min:?}, mean {mean}, max {max:?}"),
        ));
    }
    let n = t.count(row, cn, "the number of replicates (a whole number >= 1)")?;
    if n == 0 {
        return Err(t.unphysical(
            row,
            "replicates = 0: a published angle needs at least one replicate",
        ));
    }
    let reading = match cr {
        Some(c) => t.opt_num(
            row,
            c,
            "the reading error in degrees (a number >= 0), or empty",
        )?,
        None => None,
    };
    if let Some(r) = reading
        && r < 0.0
    {
        return Err(t.unphysical(row, format!("reading_error_deg = {r}: must be >= 0")));
    }

    let (std, lo, hi, mut notes) = scatter_from_range(mean, min, max, n);
    notes.insert(
        0,
        format!(
            "published summary (line {}): no per-replicate values",
            row.line
        ),
    );
    let m = Measured::from_summary(mean, std, n, lo, hi, reading, notes).with_overrides(o);
    let mut q = BTreeMap::new();
    q.insert("repose_angle".to_owned(), m);
    Ok((
        q,
        json!({ "line": row.line, "material": row.cells[cmat], "published_min_deg": min, "published_max_deg": max }),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d2_table() {
        assert_eq!(d2(2), 1.128);
        assert_eq!(d2(3), 1.693);
        assert_eq!(d2(25), 3.931);
        assert_eq!(d2(100), 3.931);
        // Monotone: a larger sample spans a wider expected range.
        for n in 2..25 {
            assert!(d2(n + 1) > d2(n));
        }
        // d2(2) = 2/√π exactly (E|X1 - X2| for standard normals).
        assert!((d2(2) - 2.0 / std::f64::consts::PI.sqrt()).abs() < 5e-4);
    }

    #[test]
    fn symmetric_bound_is_exact_for_two() {
        let (std, lo, hi, notes) = scatter_from_range(37.0, None, Some(37.0), 2);
        assert_eq!((std, lo, hi), (0.0, 37.0, 37.0));
        assert!(notes.iter().any(|n| n.contains("exact")));
        let (std, lo, _, notes) = scatter_from_range(21.0, None, Some(23.0), 3);
        assert_eq!(lo, 19.0);
        assert!((std - 4.0 / 1.693).abs() < 1e-12);
        assert!(notes.iter().any(|n| n.contains("assumed")));
    }

    #[test]
    fn both_bounds_missing() {
        let (std, lo, hi, notes) = scatter_from_range(30.0, None, None, 3);
        assert_eq!((std, lo, hi), (0.0, 30.0, 30.0));
        assert!(notes[0].contains("unknown"));
    }
}
