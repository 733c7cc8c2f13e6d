//! The measurements of a procedure, applied to a particle state from either
//! engine (the embedded world or a LIGGGHTS dump): one function, so that
//! both engines' responses come from the same code.

use std::collections::BTreeMap;

use serde_json::{Value as Json, json};

use super::resolve::Resolved;
use super::{MeasureDef, Measurement, Problem, Procedure, problem};

/// Samples taken during run steps, by measurement: (time, measured).
pub type Sampled = BTreeMap<String, Vec<(f64, Measured)>>;

/// A run's responses by name, and each measurement's details.
pub type Responses = (BTreeMap<String, f64>, serde_json::Map<String, Json>);

/// Every response of a procedure: a sampled measurement's mean, the others
/// measured on the final state `last`; with each measurement's details.
pub fn responses(
    procedure: &Procedure,
    sampled: &Sampled,
    res: &Resolved,
    last: &ParticleView<'_>,
) -> Result<Responses, Problem> {
    let mut values = BTreeMap::new();
    let mut details = serde_json::Map::new();
    for (name, def) in &procedure.measure {
        let m = match sampled.get(name).and_then(|s| mean_of_samples(s)) {
            Some(m) => m,
            None => measure(name, def, res, last)?,
        };
        values.insert(name.clone(), m.value);
        details.insert(name.clone(), m.details);
    }
    Ok((values, details))
}

/// A particle state: spheres and clump centres of mass.
pub struct ParticleView<'a> {
    /// Sphere centres \[m\].
    pub positions: &'a [[f64; 3]],
    /// Sphere radii \[m\].
    pub radii: &'a [f64],
    /// Clump centres of mass \[m\].
    pub coms: &'a [[f64; 3]],
    /// Clump masses \[kg\].
    pub masses: &'a [f64],
}

/// A particle state owned: what [`ParticleView`] borrows.
#[derive(Debug, Clone, Default)]
pub struct ParticleArrays {
    /// Sphere centres \[m\].
    pub positions: Vec<[f64; 3]>,
    /// Sphere radii \[m\].
    pub radii: Vec<f64>,
    /// Clump centres of mass \[m\].
    pub coms: Vec<[f64; 3]>,
    /// Clump masses \[kg\].
    pub masses: Vec<f64>,
}

impl ParticleArrays {
    /// The borrowed view the measurements read.
    pub fn view(&self) -> ParticleView<'_> {
        ParticleView {
            positions: &self.positions,
            radii: &self.radii,
            coms: &self.coms,
            masses: &self.masses,
        }
    }
}

/// One measured value and what the measurement reports about it.
#[derive(Debug, Clone)]
pub struct Measured {
    /// The response value in the measurement's unit.
    pub value: f64,
    /// The measurement's own report (fit, window, warnings).
    pub details: Json,
}

/// Measures `name` (its definition `def`) on `view`.
pub fn measure(
    name: &str,
    def: &MeasureDef,
    res: &Resolved,
    view: &ParticleView<'_>,
) -> Result<Measured, Problem> {
    let at = format!("procedure.measure.{name}.method");
    match &def.method {
        Measurement::BulkDensity {
            centre,
            radius,
            z_min,
            z_max,
        } => {
            let at = format!("{at}.bulk_density");
            let cyl = demflow_measure::Cylinder {
                centre: [
                    res.num(&centre[0], &format!("{at}.centre[0]"))?,
                    res.num(&centre[1], &format!("{at}.centre[1]"))?,
                ],
                radius: res.positive(radius, &format!("{at}.radius"))?,
                z_min: res.num(z_min, &format!("{at}.z_min"))?,
                z_max: res.num(z_max, &format!("{at}.z_max"))?,
            };
            let bd = demflow_measure::bulk_density(view.coms, view.masses, &cyl)
                .map_err(|e| problem(&at, e.to_string()))?;
            Ok(Measured {
                value: bd.value,
                details: serde_json::to_value(&bd).expect("serialises"),
            })
        }
        Measurement::FlankAngle(fa) => {
            let super::FlankAngleDef {
                x_range,
                z_range,
                y_range,
                base_z,
                flank,
                descends,
                lo_frac,
                hi_frac,
                min_height_particles,
            } = &**fa;
            let at = format!("{at}.flank_angle");
            let [x_min, x_max] = res.range(x_range, &format!("{at}.x_range"))?;
            let [z_min, z_max] = res.range(z_range, &format!("{at}.z_range"))?;
            let y_range = match y_range {
                Some(y) => Some(res.range(y, &format!("{at}.y_range"))?),
                None => None,
            };
            let region = demflow_measure::PlanarRegion {
                x_min,
                x_max,
                z_min,
                z_max,
                y_range,
            };
            let [x_from, x_to] = res.range(flank, &format!("{at}.flank"))?;
            let fl = demflow_measure::PlanarFlank {
                x_from,
                x_to,
                descends: *descends,
            };
            let mut cfg = demflow_measure::PlanarConfig::default();
            if let Some(e) = lo_frac {
                cfg.lo_frac = res.non_negative(e, &format!("{at}.lo_frac"))?;
            }
            if let Some(e) = hi_frac {
                cfg.hi_frac = res.positive(e, &format!("{at}.hi_frac"))?;
            }
            if let Some(e) = min_height_particles {
                cfg.min_height_particles =
                    res.non_negative(e, &format!("{at}.min_height_particles"))?;
            }
            let base = res.num(base_z, &format!("{at}.base_z"))?;
            let a = demflow_measure::planar_flank_angle(
                view.positions,
                view.radii,
                &region,
                base,
                &fl,
                &cfg,
            )
            .map_err(|e| problem(&at, e.to_string()))?;
            Ok(Measured {
                value: a.angle_deg,
                details: serde_json::to_value(&a).expect("serialises"),
            })
        }
    }
}

/// The response of a sampled measurement: the mean of its samples, with
/// their standard deviation and the samples themselves in the details.
pub fn mean_of_samples(samples: &[(f64, Measured)]) -> Option<Measured> {
    if samples.is_empty() {
        return None;
    }
    let n = samples.len() as f64;
    let mean = samples.iter().map(|(_, m)| m.value).sum::<f64>() / n;
    let sd = if samples.len() > 1 {
        (samples
            .iter()
            .map(|(_, m)| (m.value - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0))
            .sqrt()
    } else {
        f64::NAN
    };
    let list: Vec<Json> = samples
        .iter()
        .map(|(t, m)| json!({"time": t, "value": m.value, "measurement": m.details}))
        .collect();
    Some(Measured {
        value: mean,
        details: json!({
            "mean": mean, "sd": if sd.is_finite() { json!(sd) } else { Json::Null },
            "n": samples.len(), "samples": list,
        }),
    })
}
