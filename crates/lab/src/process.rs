//! Processing of the simple per-replicate tests (drop test, inclined plane,
//! bulk density, silo, chute, sieve analysis) and the dispatcher.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::input::LabInput;
use crate::measured::{Measured, Overrides, Processed};
use crate::table::{Table, check_angle};
use crate::{LabError, LabTest, repose, wall_shear};

/// What processing one lab test produced.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct LabResult {
    /// The test's `kind` tag.
    pub kind: String,
    /// The quantity a stage or validation normally targets (see
    /// [`LabTest::primary_quantity`]); `None` for the size distribution.
    pub primary: Option<String>,
    /// The processed quantities by name (names per kind in the crate docs).
    pub quantities: BTreeMap<String, Measured>,
    /// Intermediate results worth showing (per-experiment fits, e of the mean
    /// heights, ...), free-form JSON.
    pub details: serde_json::Value,
}

/// Process one lab test, reading its files. Paths in `test` are relative
/// to `base_dir`, the directory of the campaign file. A caller that keys the
/// result by the files' content reads a [`LabInput`] once, hashes it and
/// calls [`process_input`] on that same value.
pub fn process(test: &LabTest, base_dir: &Path) -> Result<LabResult, LabError> {
    process_input(test, &LabInput::read(test, base_dir)?)
}

/// Process one lab test from the bytes of its files as already read.
pub fn process_input(test: &LabTest, base_dir: &LabInput) -> Result<LabResult, LabError> {
    let o = test.overrides();
    check_override(test.kind(), "sem", o.sem)?;
    check_override(test.kind(), "reading_error", o.reading_error)?;
    let (quantities, details) = match test {
        LabTest::DropTest { file, .. } => drop_test(base_dir, file, o)?,
        LabTest::InclinedPlane { file, .. } => inclined_plane(base_dir, file, o)?,
        LabTest::InclinedPlaneMoist { file, .. } => inclined_plane_moist(base_dir, file, o)?,
        LabTest::BulkDensity { file, .. } => bulk_density(base_dir, file, o)?,
        LabTest::WallShearSteps { file, .. } => wall_shear::from_steps(base_dir, file, o)?,
        LabTest::WallShearSeries { .. } => wall_shear::from_series(base_dir, test, o)?,
        LabTest::ReposeAngle {
            file,
            test: name,
            condition,
            material,
            ..
        } => repose::repose_angle(base_dir, file, name, condition, material.as_deref(), o)?,
        LabTest::SiloDischarge {
            file,
            material,
            loadcell_summary,
            ..
        } => silo(base_dir, file, material, loadcell_summary.as_deref(), o)?,
        LabTest::ChuteRemainingMass { file, material, .. } => chute(base_dir, file, material, o)?,
        LabTest::ParticleSizeDistribution { file, .. } => psd(base_dir, file, o)?,
    };
    Ok(LabResult {
        kind: test.kind().to_owned(),
        primary: test.primary_quantity().map(str::to_owned),
        quantities,
        details,
    })
}

fn check_override(kind: &'static str, name: &str, v: Option<f64>) -> Result<(), LabError> {
    match v {
        Some(x) if !(x.is_finite() && x >= 0.0) => Err(LabError::InvalidSpec {
            kind,
            message: format!(
                "`{name}` = {x}: an uncertainty override must be a finite number >= 0"
            ),
        }),
        _ => Ok(()),
    }
}

fn drop_test(base: &LabInput, file: &Path, o: Overrides) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let c0 = t.col("start_height_mm")?;
    let cf = t.col("rebound_height_mm")?;
    let mut e = Vec::with_capacity(t.rows.len());
    let (mut sum0, mut sumf) = (0.0, 0.0);
    for row in &t.rows {
        let h0 = t.num(row, c0, "the drop height in mm (a number > 0)")?;
        let hf = t.num(row, cf, "the rebound height in mm (a number >= 0)")?;
        if h0 <= 0.0 {
            return Err(t.unphysical(
                row,
                format!("start_height_mm = {h0}: the drop height must be > 0"),
            ));
        }
        if hf < 0.0 {
            return Err(t.unphysical(
                row,
                format!("rebound_height_mm = {hf}: a height cannot be negative"),
            ));
        }
        if hf > h0 {
            return Err(t.unphysical(
                row,
                format!(
                    "rebound height {hf} mm is higher than the drop height {h0} mm \
                     (restitution coefficient would exceed 1): are the columns swapped?"
                ),
            ));
        }
        e.push((hf / h0).sqrt());
        sum0 += h0;
        sumf += hf;
    }
    // e of the mean heights differs from the mean of per-drop e by Jensen's
    // inequality (sqrt is concave); the framework prescribes per-drop e, the
    // other is kept in the details for comparison.
    let e_of_means = (sumf / sum0).sqrt();
    let m = Measured::from_replicates(e, None).with_overrides(o);
    let mut q = BTreeMap::new();
    q.insert("e".to_owned(), m);
    Ok((q, json!({ "e_of_mean_heights": e_of_means })))
}

/// Angles of one column, each checked to be in [0°, 90°).
fn angles(t: &Table, col: usize) -> Result<Vec<f64>, LabError> {
    t.rows
        .iter()
        .map(|row| {
            let a = t.num(row, col, "an angle in degrees")?;
            check_angle(t, row, col, a)?;
            Ok(a)
        })
        .collect()
}

/// μ = tan θ per test, with the angle overrides propagated through
/// dμ/dθ = sec²θ̄ (θ̄ the mean angle, in radians per degree).
fn friction_from_angles(angles: &[f64], o: Overrides, what: &str) -> (Measured, f64) {
    let mu: Vec<f64> = angles.iter().map(|a| a.to_radians().tan()).collect();
    let mean_angle = angles.iter().sum::<f64>() / angles.len() as f64;
    let k = (1.0 / mean_angle.to_radians().cos()).powi(2) * std::f64::consts::PI / 180.0;
    let mut m = Measured::from_replicates(mu, None);
    if o.sem.is_some() || o.reading_error.is_some() {
        m = m
            .with_overrides(o.scaled(k))
            .note(format!(
                "{what}: overrides given in degrees, propagated with dmu/dtheta = sec^2({mean_angle:.3} deg) = {k:.5} per degree"
            ));
    }
    (m, mean_angle.to_radians().tan())
}

fn inclined_plane(base: &LabInput, file: &Path, o: Overrides) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let sliding = angles(&t, t.col("sliding_angle_deg")?)?;
    let rolling = angles(&t, t.col("rolling_angle_deg")?)?;
    let (mu_s, mu_s_of_mean) = friction_from_angles(&sliding, o, "mu_s");
    let (mu_r, mu_r_of_mean) = friction_from_angles(&rolling, o, "mu_r");
    let mut q = BTreeMap::new();
    q.insert("mu_s".to_owned(), mu_s);
    q.insert("mu_r".to_owned(), mu_r);
    q.insert(
        "sliding_angle".to_owned(),
        Measured::from_replicates(sliding, None).with_overrides(o),
    );
    q.insert(
        "rolling_angle".to_owned(),
        Measured::from_replicates(rolling, None).with_overrides(o),
    );
    Ok((
        q,
        json!({ "mu_s_of_mean_angle": mu_s_of_mean, "mu_r_of_mean_angle": mu_r_of_mean }),
    ))
}

fn inclined_plane_moist(base: &LabInput, file: &Path, o: Overrides) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let sliding = angles(&t, t.col("sliding_angle_deg")?)?;
    let mut q = BTreeMap::new();
    q.insert(
        "sliding_angle".to_owned(),
        Measured::from_replicates(sliding, None).with_overrides(o),
    );
    Ok((q, serde_json::Value::Null))
}

fn bulk_density(base: &LabInput, file: &Path, o: Overrides) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let cv = t.col("container_volume_m3")?;
    let cm = t.col("material_mass_kg")?;
    let mut rho = Vec::with_capacity(t.rows.len());
    for row in &t.rows {
        let v = t.num(row, cv, "the container volume in m³ (a number > 0)")?;
        let m = t.num(row, cm, "the net material mass in kg (a number > 0)")?;
        if v <= 0.0 {
            return Err(t.unphysical(
                row,
                format!("container_volume_m3 = {v}: a volume must be > 0"),
            ));
        }
        if m <= 0.0 {
            return Err(t.unphysical(
                row,
                format!("material_mass_kg = {m}: the net mass must be > 0"),
            ));
        }
        rho.push(m / v);
    }
    let mut q = BTreeMap::new();
    q.insert(
        "bulk_density".to_owned(),
        Measured::from_replicates(rho, None).with_overrides(o),
    );
    Ok((q, serde_json::Value::Null))
}

fn chute(
    base: &LabInput,
    file: &Path,
    material: &str,
    o: Overrides,
) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let rows = t.select(t.col("material")?, material)?;
    let cm = t.col("remaining_mass_kg")?;
    let mut m = Vec::with_capacity(rows.len());
    for row in rows {
        let v = t.num(row, cm, "the remaining mass in kg (a number >= 0)")?;
        if v < 0.0 {
            return Err(t.unphysical(
                row,
                format!("remaining_mass_kg = {v}: a mass cannot be negative"),
            ));
        }
        m.push(v);
    }
    let mut q = BTreeMap::new();
    q.insert(
        "remaining_mass".to_owned(),
        Measured::from_replicates(m, None).with_overrides(o),
    );
    Ok((q, serde_json::Value::Null))
}

fn silo(
    base: &LabInput,
    file: &Path,
    material: &str,
    loadcell: Option<&Path>,
    o: Overrides,
) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let rows = t.select(t.col("material")?, material)?;
    let cm = t.col("mass_kg")?;
    let ct = t.col("flow_time_s")?;
    let cs = t.opt_col("scale_flow_rate_kg_s");
    let mut weighed = Vec::new();
    let mut scale = Vec::new();
    for row in rows {
        let m = t.num(row, cm, "the discharged mass in kg (a number > 0)")?;
        let dt = t.num(row, ct, "the discharge time in s (a number > 0)")?;
        if m <= 0.0 {
            return Err(t.unphysical(
                row,
                format!("mass_kg = {m}: the discharged mass must be > 0"),
            ));
        }
        if dt <= 0.0 {
            return Err(t.unphysical(
                row,
                format!("flow_time_s = {dt}: a discharge time must be > 0"),
            ));
        }
        weighed.push(m / dt);
        // The scale's own rate is optional per row: an empty cell is a
        // reading the scale did not give, not a malformed row.
        if let Some(c) = cs
            && let Some(r) = t.opt_num(row, c, "the scale's flow rate in kg/s (a number > 0)")?
        {
            if r <= 0.0 {
                return Err(t.unphysical(
                    row,
                    format!("scale_flow_rate_kg_s = {r}: a flow rate must be > 0"),
                ));
            }
            scale.push(r);
        }
    }
    let mut q = BTreeMap::new();
    let weighed = Measured::from_replicates(weighed, None)
        .with_overrides(o)
        .note("mass / flow_time per discharge");
    q.insert("mass_flow_rate_weighed".to_owned(), weighed.clone());
    if !scale.is_empty() {
        q.insert(
            "mass_flow_rate_scale".to_owned(),
            Measured::from_replicates(scale, None)
                .with_overrides(o)
                .note("the scale's flow-rate column"),
        );
    }
    let primary = match loadcell {
        Some(lc) => {
            let m = loadcell_summary(base, lc, material)?.with_overrides(o);
            q.insert("mass_flow_rate_loadcell".to_owned(), m.clone());
            m
        }
        None => weighed,
    };
    q.insert("mass_flow_rate".to_owned(), primary);
    Ok((q, serde_json::Value::Null))
}

/// The load-cell summary row of one material as a quantity.
///
/// Only mean, min and max of the trace are published. The min–max range is
/// the fluctuation of the flow over the steady discharge; without the trace
/// its standard deviation is estimated as that of a uniform distribution
/// over the range, (max − min)/√12, and with one trace (n = 1) the standard
/// error equals it, which is conservative for a time-averaged mean.
fn loadcell_summary(base: &LabInput, file: &Path, material: &str) -> Result<Measured, LabError> {
    let t = Table::read(base, file)?;
    let rows = t.select(t.col("material")?, material)?;
    if rows.len() > 1 {
        return Err(LabError::AmbiguousSelection {
            path: t.path.clone(),
            selector: format!("material = {material:?}"),
            lines: rows.iter().map(|r| r.line).collect(),
        });
    }
    let row = rows[0];
    let expect = "a flow rate in kg/s (a number > 0)";
    let mean = t.num(row, t.col("mean_kg_s")?, expect)?;
    let min = t.num(row, t.col("min_kg_s")?, expect)?;
    let max = t.num(row, t.col("max_kg_s")?, expect)?;
    if !(min > 0.0 && min <= mean && mean <= max) {
        return Err(t.unphysical(
            row,
            format!("load-cell summary needs 0 < min <= mean <= max, got min {min}, mean {mean}, max {max}"),
        ));
    }
    let std = (max - min) / 12f64.sqrt();
    Ok(Measured::from_summary(
        mean,
        std,
        1,
        min,
        max,
        None,
        vec![
            "load-cell summary (mean, min, max of one trace): std estimated as (max - min)/sqrt(12), \
             a uniform spread over the published range; n = 1, so the standard error equals it"
                .to_owned(),
        ],
    ))
}

/// Name of a sieve fraction's quantity: bounds in whole micrometres, so the
/// name has no `.` (the CLI references quantities as `test.quantity`).
fn fraction_name(lo_mm: f64, hi_mm: f64) -> String {
    format!(
        "retained_pct_{}_{}um",
        (lo_mm * 1000.0).round() as i64,
        (hi_mm * 1000.0).round() as i64
    )
}

fn psd(base: &LabInput, file: &Path, o: Overrides) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let clo = t.col("size_min_mm")?;
    let chi = t.col("size_max_mm")?;
    let cm = t.col("retained_mass_kg")?;
    let mut fractions = Vec::new();
    for row in &t.rows {
        let lo = t.num(row, clo, "a sieve size in mm (a number >= 0)")?;
        let hi = t.num(row, chi, "a sieve size in mm (a number > size_min_mm)")?;
        let m = t.num(row, cm, "the retained mass in kg (a number >= 0)")?;
        if lo < 0.0 || hi <= lo {
            return Err(t.unphysical(
                row,
                format!("sieve fraction [{lo}, {hi}] mm: need 0 <= size_min_mm < size_max_mm"),
            ));
        }
        if m < 0.0 {
            return Err(t.unphysical(
                row,
                format!("retained_mass_kg = {m}: a mass cannot be negative"),
            ));
        }
        fractions.push((row, lo, hi, m));
    }
    let total: f64 = fractions.iter().map(|f| f.3).sum();
    if total <= 0.0 {
        return Err(LabError::Unphysical {
            path: t.path.clone(),
            line: None,
            what: "the retained masses sum to 0: nothing was sieved".to_owned(),
        });
    }
    let mut q = BTreeMap::new();
    let mut listed = Vec::new();
    for (row, lo, hi, m) in fractions {
        let name = fraction_name(lo, hi);
        let pct = 100.0 * m / total;
        let prev = q.insert(
            name.clone(),
            Measured::from_replicates(vec![pct], None)
                .with_overrides(o)
                .note(format!("{lo}-{hi} mm: {m} kg of {total} kg")),
        );
        if prev.is_some() {
            return Err(t.unphysical(row, format!("sieve fraction [{lo}, {hi}] mm appears twice")));
        }
        listed.push(json!({ "name": name, "size_min_mm": lo, "size_max_mm": hi, "retained_mass_kg": m, "retained_pct": pct }));
    }
    Ok((q, json!({ "total_mass_kg": total, "fractions": listed })))
}
