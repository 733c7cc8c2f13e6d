//! What a calibrated set is valid for: the campaign's particle model as
//! `params`, `params --json` and the report state it (simulated sphere
//! radii, coarse-graining factor, volume, mass at the set's ρ_p, and the
//! content hash of the model that enters every non-lab node key).

use demflow_engine_api::ParticleModel;
use serde::{Deserialize, Serialize};

/// The particle model of a campaign, described.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleSummary {
    /// The spheres as simulated (declared × scale): centre and radius, m.
    pub spheres: Vec<demflow_engine_api::TemplateSphere>,
    /// Coarse-graining factor applied to the declared spheres.
    pub scale: f64,
    /// The declared (unscaled) radii, m.
    pub declared_radii: Vec<f64>,
    /// Volume of the simulated clump (union of its spheres), m³ (NaN, written
    /// as `null`, for a model the engine would refuse).
    #[serde(deserialize_with = "null_as_nan")]
    pub volume_m3: f64,
    /// Largest extent of the clump along any sphere-pair axis, m.
    pub length_m: f64,
    /// Density the mass is given at (the set's ρ_p), kg/m³.
    pub rho_p: Option<f64>,
    /// Mass of one clump at `rho_p`, kg.
    pub mass_kg: Option<f64>,
    /// blake3 of the canonical encoding of the model (the `particle` key
    /// component of every simulation, fill, fit, summary and params node).
    pub hash: String,
}

fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Describes `model`, with the clump mass at `rho_p` when it is known.
pub fn summary(model: &ParticleModel, rho_p: Option<f64>) -> ParticleSummary {
    let spheres = model.simulated_spheres();
    let template = demflow_dem::ClumpTemplate {
        name: "campaign clump".into(),
        spheres: spheres
            .iter()
            .map(|s| demflow_dem::TemplateSphere {
                center: demflow_dem::Vec3::from(s.center),
                radius: s.radius,
            })
            .collect(),
    };
    // Validated campaigns have positive finite radii, so this cannot fail;
    // NaN marks a model the engine would refuse too.
    let volume_m3 = template
        .mass_properties(1.0)
        .map(|m| m.volume)
        .unwrap_or(f64::NAN);
    let mut length_m: f64 = 0.0;
    for a in &spheres {
        for b in &spheres {
            let d = (0..3)
                .map(|i| (a.center[i] - b.center[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            length_m = length_m.max(d + a.radius + b.radius);
        }
    }
    let value = serde_json::to_value(model).expect("a particle model serialises");
    let hash = demflow_core::key::value_hash(&value, "particle")
        .unwrap_or_else(|e| format!("unhashable: {e}"));
    let rho_p = rho_p.filter(|r| r.is_finite() && *r > 0.0);
    ParticleSummary {
        spheres,
        scale: model.scale,
        declared_radii: model.spheres.iter().map(|s| s.radius).collect(),
        volume_m3,
        length_m,
        rho_p,
        mass_kg: rho_p.map(|r| r * volume_m3),
        hash,
    }
}

impl ParticleSummary {
    /// One line for people: `clump of 2 spheres, radii 3 + 1 mm (declared
    /// 1.5 + 0.5 mm × 2), length 8 mm, 117.3 mm³, 0.4234 g at ρ_p = 3609
    /// kg/m³, model 1a2b3c4d5e6f`.
    pub fn line(&self) -> String {
        let mm = |v: &[f64]| {
            v.iter()
                .map(|r| trim(r * 1e3))
                .collect::<Vec<_>>()
                .join(" + ")
        };
        let radii: Vec<f64> = self.spheres.iter().map(|s| s.radius).collect();
        let mut t = format!(
            "clump of {} sphere{}, radii {} mm",
            self.spheres.len(),
            if self.spheres.len() == 1 { "" } else { "s" },
            mm(&radii)
        );
        if self.scale != 1.0 {
            t.push_str(&format!(
                " (declared {} mm × {}, coarse-grained)",
                mm(&self.declared_radii),
                trim(self.scale)
            ));
        }
        t.push_str(&format!(
            ", length {} mm, {} mm³",
            trim(self.length_m * 1e3),
            trim(self.volume_m3 * 1e9)
        ));
        if let (Some(m), Some(r)) = (self.mass_kg, self.rho_p) {
            t.push_str(&format!(", {} g at ρ_p = {} kg/m³", trim(m * 1e3), trim(r)));
        }
        t.push_str(&format!(", model {}", &self.hash[..self.hash.len().min(12)]));
        t
    }
}

/// Four significant digits without trailing zeros.
fn trim(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_coarse_grained_clump_is_eight_times_the_volume() {
        let one = summary(&ParticleModel::iron_ore_clump(), Some(3609.0));
        let two = summary(&ParticleModel::iron_ore_clump().with_scale(2.0), Some(3609.0));
        // Disjoint spheres: exact union, 4/3 π (1.5³ + 0.5³) mm³ = 14.661 mm³.
        assert!((one.volume_m3 - 14.660_765_716_752_37e-9).abs() < 1e-20);
        assert!((two.volume_m3 / one.volume_m3 - 8.0).abs() < 1e-12);
        assert!((one.length_m - 4e-3).abs() < 1e-15 && (two.length_m - 8e-3).abs() < 1e-15);
        assert_eq!(two.spheres[0].radius, 3e-3);
        assert_eq!(two.declared_radii, vec![1.5e-3, 0.5e-3]);
        assert_ne!(one.hash, two.hash);
        let line = two.line();
        assert!(line.contains("radii 3 + 1 mm"), "{line}");
        assert!(line.contains("declared 1.5 + 0.5 mm × 2"), "{line}");
        assert!(line.contains("0.4233 g"), "{line}");
    }
}
