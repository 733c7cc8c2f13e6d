//! A processed lab quantity with its scatter and uncertainty (issue 8).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Quantities and details of one test, as each kind's processing returns
/// them.
pub(crate) type Processed = (BTreeMap<String, Measured>, serde_json::Value);

/// One processed lab quantity: the mean of its replicates, their scatter and
/// the combined standard uncertainty of the mean.
///
/// All fields are in the quantity's own unit (see the table in the crate
/// docs). The struct is cached as JSON by the CLI, so every field is a plain
/// finite number: where the data do not allow an estimate (a single
/// replicate, a published summary without bounds) the estimate is 0 and a
/// line in `notes` says so.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct Measured {
    /// Mean of the replicates (or the published mean).
    pub value: f64,
    /// Sample standard deviation of the replicates (n − 1 denominator), or an
    /// estimate of it from a published range (see `notes`).
    pub std: f64,
    /// Number of replicates behind `value`.
    pub n: usize,
    /// Standard error of the mean, `std / √n`, unless the campaign overrides it.
    pub sem: f64,
    /// Smallest replicate (or published minimum).
    pub min: f64,
    /// Largest replicate (or published maximum).
    pub max: f64,
    /// Stated reading error of one reading (a ± half-width, same unit as
    /// `value`), if the data or the campaign give one.
    pub reading_error: Option<f64>,
    /// Combined standard uncertainty of `value`:
    /// `combine_lab_uncertainty(sem, reading_error)` (see [`combined_uncertainty`]).
    pub uncertainty: f64,
    /// The per-replicate values `value` is the mean of (empty when only a
    /// summary was published).
    pub replicates: Vec<f64>,
    /// How the numbers were obtained where that is not the plain rule
    /// (estimates, overrides, missing data).
    pub notes: Vec<String>,
}

/// Campaign overrides of the uncertainty components of a test's quantities,
/// in the unit of the quantity the lab read (see the crate docs, per kind).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Overrides {
    /// Replaces the standard error of the mean.
    pub sem: Option<f64>,
    /// Replaces (or supplies) the reading error.
    pub reading_error: Option<f64>,
}

impl Overrides {
    /// The overrides multiplied by `k`, for a quantity derived from the read
    /// one by a function with local slope `k` (first-order propagation).
    pub fn scaled(self, k: f64) -> Overrides {
        Overrides {
            sem: self.sem.map(|s| s * k.abs()),
            reading_error: self.reading_error.map(|r| r * k.abs()),
        }
    }
}

/// Combined standard uncertainty of a lab mean from its standard error and
/// an optional reading error.
///
/// Delegates to [`demflow_fit::uncertainty::combine_lab_uncertainty`], which
/// owns the convention (root-sum-square, the reading error taken as the
/// half-width a of a uniform distribution, u = a/√3, not divided by √n), so
/// that lab targets and the fit propagation agree.
pub fn combined_uncertainty(sem: f64, reading_error: Option<f64>) -> f64 {
    demflow_fit::uncertainty::combine_lab_uncertainty(
        sem,
        reading_error.unwrap_or(0.0),
        demflow_fit::uncertainty::ReadingErrorConvention::default(),
    )
}

/// Sample mean and sample standard deviation (n − 1; 0 for one value).
pub(crate) fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, 0.0);
    }
    let ss: f64 = xs.iter().map(|x| (x - mean).powi(2)).sum();
    (mean, (ss / (n - 1.0)).sqrt())
}

impl Measured {
    /// Summarise replicates (at least one; callers guarantee it because an
    /// empty selection is already an error).
    pub fn from_replicates(replicates: Vec<f64>, reading_error: Option<f64>) -> Measured {
        assert!(
            !replicates.is_empty(),
            "Measured needs at least one replicate"
        );
        let (value, std) = mean_std(&replicates);
        let n = replicates.len();
        let min = replicates.iter().copied().fold(f64::INFINITY, f64::min);
        let max = replicates.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let sem = std / (n as f64).sqrt();
        let mut notes = Vec::new();
        if n == 1 {
            notes.push(
                "single replicate: no scatter estimate, the standard error is 0 and the \
                 uncertainty is the reading error alone"
                    .to_owned(),
            );
        }
        Measured {
            value,
            std,
            n,
            sem,
            min,
            max,
            reading_error,
            uncertainty: combined_uncertainty(sem, reading_error),
            replicates,
            notes,
        }
    }

    /// A quantity known only from a published summary.
    #[allow(clippy::too_many_arguments)]
    pub fn from_summary(
        value: f64,
        std: f64,
        n: usize,
        min: f64,
        max: f64,
        reading_error: Option<f64>,
        notes: Vec<String>,
    ) -> Measured {
        let sem = if n > 0 { std / (n as f64).sqrt() } else { std };
        Measured {
            value,
            std,
            n,
            sem,
            min,
            max,
            reading_error,
            uncertainty: combined_uncertainty(sem, reading_error),
            replicates: Vec::new(),
            notes,
        }
    }

    /// Apply campaign overrides and recompute `uncertainty`; each override
    /// leaves a note with the value it replaced.
    pub fn with_overrides(mut self, o: Overrides) -> Measured {
        if let Some(sem) = o.sem {
            self.notes.push(format!(
                "standard error overridden by the campaign: {sem} (computed {})",
                self.sem
            ));
            self.sem = sem;
        }
        if let Some(r) = o.reading_error {
            self.notes.push(match self.reading_error {
                Some(old) => {
                    format!("reading error overridden by the campaign: {r} (data said {old})")
                }
                None => format!("reading error supplied by the campaign: {r}"),
            });
            self.reading_error = Some(r);
        }
        self.uncertainty = combined_uncertainty(self.sem, self.reading_error);
        self
    }

    /// Add a note (builder style).
    pub fn note(mut self, note: impl Into<String>) -> Measured {
        self.notes.push(note.into());
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replicates_summary() {
        let m = Measured::from_replicates(vec![1.0, 2.0, 3.0, 6.0], None);
        assert_eq!(m.value, 3.0);
        // deviations -2 -1 0 3 → ss 14, /3
        assert!((m.std - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((m.sem - m.std / 2.0).abs() < 1e-12);
        assert_eq!((m.min, m.max, m.n), (1.0, 6.0, 4));
        // Without a reading error the combined uncertainty is the SEM itself.
        assert!((m.uncertainty - m.sem).abs() < 1e-12);
        assert!(m.notes.is_empty());
    }

    #[test]
    fn single_replicate_is_noted() {
        let m = Measured::from_replicates(vec![5.0], Some(1.0));
        assert_eq!((m.std, m.sem), (0.0, 0.0));
        assert_eq!(m.notes.len(), 1);
        assert!(m.uncertainty > 0.0, "reading error alone must remain");
    }

    #[test]
    fn overrides_replace_components() {
        let m = Measured::from_replicates(vec![1.0, 3.0], None);
        let o = m.clone().with_overrides(Overrides {
            sem: Some(0.0),
            reading_error: None,
        });
        assert_eq!(o.sem, 0.0);
        assert_eq!(o.uncertainty, 0.0);
        let r = m.with_overrides(Overrides {
            sem: Some(0.3),
            reading_error: Some(0.4),
        });
        assert_eq!(r.reading_error, Some(0.4));
        assert_eq!(r.uncertainty, combined_uncertainty(0.3, Some(0.4)));
        assert_eq!(r.notes.len(), 2);
        // More reading error can only increase the combined uncertainty.
        assert!(r.uncertainty > 0.3);
    }

    #[test]
    fn reading_error_is_a_uniform_half_width() {
        // The fit crate's convention: u_read = a/√3, then root-sum-square
        // with the SEM: a = 0.4·√3 gives u_read = 0.4, and 0.3–0.4–0.5.
        let u = combined_uncertainty(0.3, Some(0.4 * 3f64.sqrt()));
        assert!((u - 0.5).abs() < 1e-12, "{u}");
        assert_eq!(combined_uncertainty(0.3, None), 0.3);
    }

    #[test]
    fn json_round_trip() {
        let m = Measured::from_replicates(vec![0.5, 0.7], Some(0.01));
        let s = serde_json::to_string(&m).unwrap();
        let back: Measured = serde_json::from_str(&s).unwrap();
        // serde_json without its `float_roundtrip` feature may be off by one
        // ulp when parsing, so compare to a few ulps rather than bit-exactly.
        let close = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(b.abs());
        assert!(close(m.value, back.value) && close(m.std, back.std) && close(m.sem, back.sem));
        assert!(close(m.uncertainty, back.uncertainty));
        assert_eq!(
            (m.n, m.min, m.max, m.reading_error),
            (back.n, back.min, back.max, back.reading_error)
        );
        assert_eq!((&m.replicates, &m.notes), (&back.replicates, &back.notes));
    }
}
