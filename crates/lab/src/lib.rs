//! Lab data processing for DEM calibration (framework boxes 1 and 3): the
//! CSV files of one lab test in, named quantities with their scatter and
//! uncertainty out.
//!
//! A campaign lists its lab tests as [`LabTest`] values (serde, tagged by
//! `kind`, unknown keys rejected); [`process`] reads the files (paths
//! relative to the campaign directory) and returns a [`LabResult`] whose
//! quantities are [`Measured`] values.
//!
//! # Quantities per kind
//!
//! | `kind` | columns read | quantity | unit | rule |
//! | --- | --- | --- | --- | --- |
//! | `drop_test` | `start_height_mm`, `rebound_height_mm` | `e` | – | e = √(h_f/h_0) per drop; mean over drops |
//! | `inclined_plane` | `sliding_angle_deg`, `rolling_angle_deg` | `mu_s`, `mu_r` | – | μ = tan θ per test; mean over tests |
//! | | | `sliding_angle`, `rolling_angle` | ° | mean over tests |
//! | `inclined_plane_moist` | `sliding_angle_deg` | `sliding_angle` | ° | mean over tests |
//! | `bulk_density` | `container_volume_m3`, `material_mass_kg` | `bulk_density` | kg/m³ | ρ_b = m/V per test |
//! | `wall_shear_steps` | `experiment`, `normal_stress_kpa`, `mean_shear_stress_kpa` | `wall_friction_angle` | ° | per experiment least squares τ = a + bσ, φ_w = atan b; mean over experiments |
//! | `wall_shear_series` | `time_s`, `shear_force_n` (+ `normal_force_n`, `step`, `experiment`) | `wall_friction_angle` | ° | per step: σ = (hanger + carrier + material)·g/A (or mean normal force/A), τ = mean shear force/A over the window; then as above |
//! | `repose_angle` | `test`, `material`, `condition`, `mean_deg`, `min_deg`, `max_deg`, `replicates` (+ `reading_error_deg`) | `repose_angle` | ° | published mean; std = (max − min)/d2(n) |
//! | `silo_discharge` | `material`, `mass_kg`, `flow_time_s` (+ `scale_flow_rate_kg_s`) | `mass_flow_rate_weighed` | kg/s | mass/flow_time per discharge |
//! | | | `mass_flow_rate_scale` | kg/s | the scale's column, when present |
//! | | load-cell summary: `material`, `min_kg_s`, `max_kg_s`, `mean_kg_s` | `mass_flow_rate_loadcell` | kg/s | the published mean; std = (max − min)/√12 |
//! | | | `mass_flow_rate` | kg/s | the load-cell mean when a summary is given (the validation target), else `mass_flow_rate_weighed` |
//! | `chute_remaining_mass` | `material`, `remaining_mass_kg` | `remaining_mass` | kg | mean over tests |
//! | `particle_size_distribution` | `size_min_mm`, `size_max_mm`, `retained_mass_kg` | `retained_pct_<lo>_<hi>um` | % | 100·m/Σm per fraction (bounds in µm so names have no `.`) |
//!
//! [`LabTest::primary_quantity`] names the quantity a stage normally
//! targets (`mu_r` for the dry inclined plane, whose rolling friction is a
//! direct parameter; the sliding μ is also reported).
//!
//! # Uncertainty (issue 8)
//!
//! Every quantity carries `std` (sample, n − 1), `sem = std/√n`, an
//! optional `reading_error` and `uncertainty`, the combined standard
//! uncertainty of the mean from [`combined_uncertainty`]. The campaign may
//! override `sem` and/or `reading_error` per test; the overrides are in the
//! unit of the quantity the lab *read*: e for the drop test, degrees for the
//! inclined planes (propagated to μ by dμ/dθ = sec²θ̄ at the mean angle), the
//! wall friction angle and the repose angle, kg/m³, kg/s, kg, and percentage
//! points for the size fractions.
//!
//! # Choices checked against the published summaries
//!
//! The drop test uses the mean of per-drop e (the framework's rule): 0.607 →
//! 0.61 (pp) and 0.555 → 0.56 (pw). √(mean h_f / mean h_0) gives 0.613 and
//! 0.559, which round the same; it is kept in the details as
//! `e_of_mean_heights`. Likewise the mean of per-test tan θ (0.4654, 0.1034)
//! and tan of the mean angle (0.4652, 0.1033) agree to the published 0.47
//! and 0.10. The wall shear uses the published per-step normal stress, which
//! equals (hanger + 0.5 kg + 0.3 kg sample)·g/A for a 95 mm ring.

#![warn(missing_docs)]

mod error;
mod input;
mod measured;
mod process;
mod repose;
mod spec;
mod table;
mod wall_shear;

pub use error::LabError;
pub use measured::{Measured, Overrides, combined_uncertainty};
pub use input::{InputFileError, LabInput, MAX_INPUT_BYTES, read_input_file};
pub use process::{LabResult, process, process_input};
pub use spec::{
    DEFAULT_CARRIER_MASS_KG, DEFAULT_GRAVITY, DEFAULT_RING_DIAMETER_M, LabTest, ShearStep,
};
