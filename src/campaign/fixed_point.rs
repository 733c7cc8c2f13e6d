//! Validation of `fixed_point: {max_rounds: N, tolerance: T}` and
//! `coupling: {step: S}`.

use serde_saphyr::Spanned;

use super::schema::{RawCoupling, RawFixedPoint};
use super::{CampaignError, Coupling, FixedPoint};

/// Most rounds a campaign may ask for. Every round is a copy of the coupled
/// stages' nodes, and an iteration that has not settled in ten rounds is
/// not converging (each round of a contracting coupling shrinks the move by
/// the coupling's gain, so ten rounds reduce even a gain of 0.7 to 3 %).
pub const MAX_ROUNDS: usize = 10;

/// The validated block; errors name the file, line and field.
pub(super) fn fixed_point(
    file: &str,
    raw: Option<&Spanned<RawFixedPoint>>,
) -> Result<Option<FixedPoint>, CampaignError> {
    let Some(raw) = raw else {
        return Ok(None);
    };
    let loc = &raw.referenced;
    let err = |field: &str, message: String| CampaignError::Invalid {
        file: file.to_string(),
        line: loc.line(),
        column: loc.column(),
        field: format!("fixed_point.{field}"),
        message,
    };
    let max_rounds = raw.value.max_rounds as usize;
    if !(1..=MAX_ROUNDS).contains(&max_rounds) {
        return Err(err(
            "max_rounds",
            format!(
                "{max_rounds}: expected a whole number of re-calibration rounds from 1 to {MAX_ROUNDS} (each round re-runs every stage that used a provisional value)"
            ),
        ));
    }
    let tolerance = raw
        .value
        .tolerance
        .unwrap_or(demflow_fit::fixed_point::DEFAULT_TOLERANCE);
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(err(
            "tolerance",
            format!(
                "{tolerance}: expected a number > 0, in standard uncertainties of each calibrated value (default {})",
                demflow_fit::fixed_point::DEFAULT_TOLERANCE
            ),
        ));
    }
    Ok(Some(FixedPoint {
        max_rounds,
        tolerance,
    }))
}

/// Default sweep half-width: a tenth of the range the calibrating stage
/// explores, large enough to rise above seed scatter in the rigs where the
/// coupling matters (issue 19: 3.5° over 0.5 of μ_pp,s) and small enough
/// for a local derivative.
pub const DEFAULT_COUPLING_STEP: f64 = 0.1;

/// The validated `coupling:` block.
pub(super) fn coupling(
    file: &str,
    raw: Option<&Spanned<RawCoupling>>,
) -> Result<Option<Coupling>, CampaignError> {
    let Some(raw) = raw else {
        return Ok(None);
    };
    let step = raw.value.step.unwrap_or(DEFAULT_COUPLING_STEP);
    if !(step.is_finite() && step > 0.0 && step <= 0.5) {
        return Err(CampaignError::Invalid {
            file: file.to_string(),
            line: raw.referenced.line(),
            column: raw.referenced.column(),
            field: "coupling.step".into(),
            message: format!(
                "{step}: expected a fraction of the calibrating stage's design range in (0, 0.5] (default {DEFAULT_COUPLING_STEP})"
            ),
        });
    }
    Ok(Some(Coupling { step }))
}
