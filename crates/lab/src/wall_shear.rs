//! Jenike wall shear: angle of wall friction from the τ–σ line of each
//! experiment, from per-step means or from raw shear-force time series.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::input::LabInput;
use crate::measured::{Measured, Overrides, Processed, mean_std};
use crate::spec::DEFAULT_RING_DIAMETER_M;
use crate::table::Table;
use crate::{LabError, LabTest};

/// The (σ, τ) points of one experiment, in kPa.
struct Experiment {
    id: String,
    sigma: Vec<f64>,
    tau: Vec<f64>,
    /// Extra per-step information for the details.
    steps: Vec<serde_json::Value>,
}

/// Fit τ = a + b σ per experiment, φ_w = atan b, and summarise the angles.
fn summarise(
    path: &Path,
    experiments: Vec<Experiment>,
    o: Overrides,
) -> Result<Processed, LabError> {
    let mut angles = Vec::with_capacity(experiments.len());
    let mut details = Vec::with_capacity(experiments.len());
    let mut single_fit_se = None;
    for ex in experiments {
        let fit =
            demflow_fit::fit_polynomial(&ex.sigma, &ex.tau, 1).map_err(|source| LabError::Fit {
                path: path.to_path_buf(),
                what: format!("tau = a + b*sigma of experiment {}", ex.id),
                source,
            })?;
        let (a, b) = (fit.coeffs[0], fit.coeffs[1]);
        if b < 0.0 {
            return Err(LabError::Unphysical {
                path: path.to_path_buf(),
                line: None,
                what: format!(
                    "experiment {}: shear stress falls with normal stress (slope {b:.4}), \
                     giving a negative wall friction angle; check the load order and the \
                     sign of the shear force",
                    ex.id
                ),
            });
        }
        let phi = b.atan().to_degrees();
        // dφ/db = 1/(1 + b²): first-order propagation of the slope's
        // standard error into degrees (0 when the fit has no residual dof).
        let slope_se = fit.covariance[1][1].max(0.0).sqrt();
        let phi_se = (slope_se / (1.0 + b * b)).to_degrees();
        single_fit_se = (fit.dof > 0).then_some(phi_se);
        angles.push(phi);
        details.push(json!({
            "experiment": ex.id,
            "intercept_kpa": a,
            "slope": b,
            "wall_friction_angle_deg": phi,
            "wall_friction_angle_fit_se_deg": phi_se,
            "r2": fit.r2,
            "normal_stress_kpa": ex.sigma,
            "shear_stress_kpa": ex.tau,
            "steps": ex.steps,
        }));
    }
    let n = angles.len();
    let mut m = Measured::from_replicates(angles, None);
    if n == 1 {
        // One experiment gives no between-experiment scatter; the slope's
        // standard error from the four-load fit is the best available
        // estimate of the standard error of φ_w.
        if let Some(se) = single_fit_se {
            // Replaces the generic "single replicate, SEM 0" note.
            m.notes.clear();
            m.sem = se;
            m.uncertainty = crate::measured::combined_uncertainty(se, m.reading_error);
            m.notes.push(format!(
                "one experiment: standard error taken from the fit's slope standard error ({se:.4} deg)"
            ));
        }
    }
    let m = m
        .with_overrides(o)
        .note("per experiment: least-squares tau = a + b*sigma, angle = atan(b); value = mean over experiments");
    let mut q = BTreeMap::new();
    q.insert("wall_friction_angle".to_owned(), m);
    Ok((q, json!({ "experiments": details })))
}

/// Group rows by the `experiment` column in first-seen order.
fn group<T>(items: impl Iterator<Item = (String, T)>) -> Vec<(String, Vec<T>)> {
    let mut out: Vec<(String, Vec<T>)> = Vec::new();
    for (k, v) in items {
        match out.iter_mut().find(|(id, _)| *id == k) {
            Some((_, vs)) => vs.push(v),
            None => out.push((k, vec![v])),
        }
    }
    out
}

/// Per-step means file: `experiment,normal_stress_kpa,mean_shear_stress_kpa`
/// (other columns such as the hanger load are ignored). The published normal
/// stress is used as is; it already includes carrier and sample weight.
pub(crate) fn from_steps(
    base: &LabInput,
    file: &Path,
    o: Overrides,
) -> Result<Processed, LabError> {
    let t = Table::read(base, file)?;
    let ce = t.col("experiment")?;
    let cs = t.col("normal_stress_kpa")?;
    let ct = t.col("mean_shear_stress_kpa")?;
    // Optional cross-check column: the total mass on the shear plane.
    let cmass = t.opt_col("normal_mass_kg");
    let default_area = std::f64::consts::PI * DEFAULT_RING_DIAMETER_M.powi(2) / 4.0;
    let mut points = Vec::with_capacity(t.rows.len());
    for row in &t.rows {
        let s = t.num(row, cs, "the normal stress in kPa (a number > 0)")?;
        let tau = t.num(row, ct, "the mean shear stress in kPa (a number >= 0)")?;
        if s <= 0.0 {
            return Err(t.unphysical(row, format!("normal_stress_kpa = {s}: must be > 0")));
        }
        if tau < 0.0 {
            return Err(t.unphysical(row, format!("mean_shear_stress_kpa = {tau}: must be >= 0")));
        }
        let mut step = json!({ "line": row.line });
        if let Some(c) = cmass
            && let Some(m) = t.opt_num(row, c, "the normal mass in kg, or empty")?
        {
            // Only reported, not used: the ring of another campaign may
            // differ from the default 95 mm one.
            step["normal_stress_from_mass_95mm_ring_kpa"] =
                json!(m * crate::spec::DEFAULT_GRAVITY / default_area / 1000.0);
        }
        points.push((row.cells[ce].clone(), (s, tau, step)));
    }
    let experiments = group(points.into_iter())
        .into_iter()
        .map(|(id, pts)| Experiment {
            id,
            sigma: pts.iter().map(|p| p.0).collect(),
            tau: pts.iter().map(|p| p.1).collect(),
            steps: pts.iter().map(|p| p.2.clone()).collect(),
        })
        .collect();
    summarise(&t.path, experiments, o)
}

/// One parsed sample of a raw series.
struct Sample {
    line: u64,
    time: f64,
    shear: f64,
    normal: Option<f64>,
    step: Option<String>,
}

fn invalid(message: String) -> LabError {
    LabError::InvalidSpec {
        kind: "wall_shear_series",
        message,
    }
}

/// Raw series: `time_s, shear_force_n` and optionally `normal_force_n`,
/// `step`, `experiment`. Each configured step averages the rows in its
/// window; the same step windows apply to every experiment in the file.
pub(crate) fn from_series(
    base: &LabInput,
    test: &LabTest,
    o: Overrides,
) -> Result<Processed, LabError> {
    let LabTest::WallShearSeries {
        file,
        steps,
        material_mass_kg,
        carrier_mass_kg,
        ring_area_m2,
        ring_diameter_m,
        gravity,
        ..
    } = test
    else {
        unreachable!("from_series is only called for WallShearSeries")
    };
    let area = match (ring_area_m2, ring_diameter_m) {
        (Some(_), Some(_)) => {
            return Err(invalid(
                "give either `ring_area_m2` or `ring_diameter_m`, not both".to_owned(),
            ));
        }
        (Some(a), None) => *a,
        (None, d) => {
            let d = d.unwrap_or(DEFAULT_RING_DIAMETER_M);
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(format!("`ring_diameter_m` = {d}: must be > 0")));
            }
            std::f64::consts::PI * d * d / 4.0
        }
    };
    if !(area.is_finite() && area > 0.0) {
        return Err(invalid(format!("`ring_area_m2` = {area}: must be > 0")));
    }
    for (name, v) in [
        ("material_mass_kg", *material_mass_kg),
        ("carrier_mass_kg", *carrier_mass_kg),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(invalid(format!("`{name}` = {v}: a mass must be >= 0")));
        }
    }
    if !(gravity.is_finite() && *gravity > 0.0) {
        return Err(invalid(format!("`gravity` = {gravity}: must be > 0")));
    }
    if steps.len() < 2 {
        return Err(invalid(format!(
            "{} load step(s) given: the tau-sigma line needs at least 2 (the dissertation used 4)",
            steps.len()
        )));
    }
    for (i, s) in steps.iter().enumerate() {
        let i = i + 1;
        if s.step.is_none() && s.start_s.is_none() && s.end_s.is_none() {
            return Err(invalid(format!(
                "step {i} selects no rows: give `start_s` and `end_s` (the steady window) and/or `step`"
            )));
        }
        for (name, v) in [("start_s", s.start_s), ("end_s", s.end_s)] {
            if let Some(v) = v
                && !v.is_finite()
            {
                return Err(invalid(format!(
                    "step {i}: {name} = {v} must be a finite time"
                )));
            }
        }
        if let (Some(a), Some(b)) = (s.start_s, s.end_s)
            && a >= b
        {
            return Err(invalid(format!(
                "step {i}: start_s = {a} must be < end_s = {b}"
            )));
        }
        if let Some(h) = s.hanger_load_kg
            && !(h.is_finite() && h >= 0.0)
        {
            return Err(invalid(format!(
                "step {i}: hanger_load_kg = {h} must be >= 0"
            )));
        }
    }

    let t = Table::read(base, file)?;
    let ctime = t.col("time_s")?;
    let cshear = t.col("shear_force_n")?;
    let cnormal = t.opt_col("normal_force_n");
    let cstep = t.opt_col("step");
    let cexp = t.opt_col("experiment");
    if steps.iter().any(|s| s.step.is_some()) && cstep.is_none() {
        t.col("step")?;
    }
    if steps.iter().any(|s| s.hanger_load_kg.is_none()) && cnormal.is_none() {
        // Without a hanger load the normal stress can only be measured.
        t.col("normal_force_n")?;
    }

    let mut samples = Vec::with_capacity(t.rows.len());
    for row in &t.rows {
        let time = t.num(row, ctime, "a time in s")?;
        let shear = t.num(row, cshear, "a shear force in N")?;
        let normal = match cnormal {
            Some(c) => t.opt_num(row, c, "a normal force in N, or empty")?,
            None => None,
        };
        let exp = cexp.map_or_else(|| "1".to_owned(), |c| row.cells[c].clone());
        samples.push((
            exp,
            Sample {
                line: row.line,
                time,
                shear,
                normal,
                step: cstep.map(|c| row.cells[c].clone()),
            },
        ));
    }

    let mut experiments = Vec::new();
    for (id, rows) in group(samples.into_iter()) {
        let mut ex = Experiment {
            id: id.clone(),
            sigma: Vec::new(),
            tau: Vec::new(),
            steps: Vec::new(),
        };
        for (i, s) in steps.iter().enumerate() {
            let sel: Vec<&Sample> = rows
                .iter()
                .filter(|r| {
                    s.step.as_ref().is_none_or(|id| r.step.as_ref() == Some(id))
                        && s.start_s.is_none_or(|a| r.time >= a)
                        && s.end_s.is_none_or(|b| r.time <= b)
                })
                .collect();
            if sel.is_empty() {
                return Err(no_rows(&t.path, &id, i + 1, s, &rows));
            }
            let shear: Vec<f64> = sel.iter().map(|r| r.shear).collect();
            let (shear_mean, shear_std) = mean_std(&shear);
            let sigma_pa = match s.hanger_load_kg {
                Some(h) => (h + carrier_mass_kg + material_mass_kg) * gravity / area,
                None => {
                    let normal: Vec<f64> = sel.iter().filter_map(|r| r.normal).collect();
                    if normal.is_empty() {
                        return Err(LabError::Unphysical {
                            path: t.path.clone(),
                            line: Some(sel[0].line),
                            what: format!(
                                "experiment {id}, step {}: no hanger load given and every \
                                 normal_force_n cell in the window is empty",
                                i + 1
                            ),
                        });
                    }
                    mean_std(&normal).0 / area
                }
            };
            let tau_pa = shear_mean / area;
            if sigma_pa <= 0.0 {
                return Err(LabError::Unphysical {
                    path: t.path.clone(),
                    line: Some(sel[0].line),
                    what: format!(
                        "experiment {id}, step {}: normal stress {sigma_pa} Pa must be > 0",
                        i + 1
                    ),
                });
            }
            if tau_pa < 0.0 {
                return Err(LabError::Unphysical {
                    path: t.path.clone(),
                    line: Some(sel[0].line),
                    what: format!(
                        "experiment {id}, step {}: mean shear force {shear_mean} N is negative; \
                         record the force resisting the liner's motion as positive",
                        i + 1
                    ),
                });
            }
            ex.sigma.push(sigma_pa / 1000.0);
            ex.tau.push(tau_pa / 1000.0);
            ex.steps.push(json!({
                "step": i + 1,
                "samples": sel.len(),
                "first_line": sel[0].line,
                "last_line": sel[sel.len() - 1].line,
                "shear_force_mean_n": shear_mean,
                "shear_force_std_n": shear_std,
                "normal_stress_from": if s.hanger_load_kg.is_some() { "hanger load" } else { "normal_force_n" },
            }));
        }
        experiments.push(ex);
    }
    let (q, mut details) = summarise(&t.path, experiments, o)?;
    details["ring_area_m2"] = json!(area);
    Ok((q, details))
}

fn no_rows(
    path: &Path,
    exp: &str,
    i: usize,
    s: &crate::spec::ShearStep,
    rows: &[Sample],
) -> LabError {
    let mut selector = format!("experiment {exp:?}, load step {i}");
    if let Some(id) = &s.step {
        selector.push_str(&format!(", step = {id:?}"));
    }
    if s.start_s.is_some() || s.end_s.is_some() {
        selector.push_str(&format!(
            ", time_s in [{}, {}]",
            s.start_s.map_or("-inf".to_owned(), |v| v.to_string()),
            s.end_s.map_or("inf".to_owned(), |v| v.to_string())
        ));
    }
    let tmin = rows.iter().map(|r| r.time).fold(f64::INFINITY, f64::min);
    let tmax = rows
        .iter()
        .map(|r| r.time)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut present = vec![format!("time_s from {tmin} to {tmax}")];
    let mut ids: Vec<&str> = Vec::new();
    for r in rows {
        if let Some(id) = r.step.as_deref()
            && !ids.contains(&id)
        {
            ids.push(id);
        }
    }
    if !ids.is_empty() {
        present.push(format!("step ids {}", ids.join(" ")));
    }
    LabError::NoRowsSelected {
        path: PathBuf::from(path),
        selector,
        present,
    }
}
