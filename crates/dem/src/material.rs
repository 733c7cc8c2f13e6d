//! Materials and per-material-pair interaction properties.
//!
//! Every particle template and every wall has a [`MaterialId`]. Elastic
//! properties belong to a material; restitution, friction, rolling friction
//! and cohesion energy density belong to a *pair* of materials, as LIGGGHTS's
//! `peratomtypepair` properties do (particle–particle and particle–wall).

use serde::{Deserialize, Serialize};

// The ranges are the parameter table's: campaign validation decides them,
// the engine only refuses what bypassed it (`demflow_engine_api::params`).
use demflow_engine_api::params::{ENERGY_DENSITY, FRICTION, POISSON, RESTITUTION, YOUNG};

use crate::error::DemError;

/// Index of a material in the world's material table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MaterialId(pub u32);

/// Elastic properties of one material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// A name for messages (e.g. "iron ore", "perspex").
    pub name: String,
    /// Young's modulus E in Pa.
    pub young: f64,
    /// Poisson's ratio ν.
    pub poisson: f64,
}

/// Interaction properties of a pair of materials.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interaction {
    /// Coefficient of restitution e, 0.05 < e ≤ 1 (LIGGGHTS's range).
    pub restitution: f64,
    /// Coulomb sliding friction coefficient μ.
    pub friction: f64,
    /// CDT rolling friction coefficient μ_r.
    pub rolling_friction: f64,
    /// SJKR cohesion (pair) or adhesion (wall) energy density ED in J/m³; 0 disables it.
    pub cohesion_energy_density: f64,
}

impl Default for Interaction {
    fn default() -> Self {
        Interaction {
            restitution: 0.5,
            friction: 0.5,
            rolling_friction: 0.0,
            cohesion_energy_density: 0.0,
        }
    }
}

/// Precomputed coefficients of one material pair (`docs/physics.md` §2, "Effective properties").
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PairCoeffs {
    /// E* = 1 / [(1−ν_i²)/E_i + (1−ν_j²)/E_j]
    pub e_star: f64,
    /// G* = 1 / [2(2−ν_i)(1+ν_i)/E_i + 2(2−ν_j)(1+ν_j)/E_j]
    pub g_star: f64,
    /// −2 sqrt(5/6) β, with β = ln e / sqrt(ln² e + π²); non-negative.
    pub damp: f64,
    /// Sliding friction μ.
    pub mu: f64,
    /// Rolling friction μ_r.
    pub mu_r: f64,
    /// Cohesion/adhesion energy density ED.
    pub ed: f64,
}

/// sqrt(5/6) to the digits LIGGGHTS's normal_model_hertz.h uses.
const SQRT_FIVE_OVER_SIX: f64 = 0.912_870_929_175_276_9;

impl PairCoeffs {
    /// Effective coefficients of materials `a`, `b` with interaction `it`.
    pub fn new(a: &Material, b: &Material, it: &Interaction) -> PairCoeffs {
        let e_star = 1.0
            / ((1.0 - a.poisson * a.poisson) / a.young + (1.0 - b.poisson * b.poisson) / b.young);
        let g_star = 1.0
            / (2.0 * (2.0 - a.poisson) * (1.0 + a.poisson) / a.young
                + 2.0 * (2.0 - b.poisson) * (1.0 + b.poisson) / b.young);
        let ln_e = it.restitution.ln();
        let beta = ln_e / (ln_e * ln_e + std::f64::consts::PI * std::f64::consts::PI).sqrt();
        PairCoeffs {
            e_star,
            g_star,
            damp: -2.0 * SQRT_FIVE_OVER_SIX * beta,
            mu: it.friction,
            mu_r: it.rolling_friction,
            ed: it.cohesion_energy_density,
        }
    }
}

/// The materials of a world and the symmetric table of their pair interactions.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct MaterialTable {
    materials: Vec<Material>,
    interactions: Vec<Option<Interaction>>,
    coeffs: Vec<PairCoeffs>,
}

impl MaterialTable {
    /// Number of materials.
    pub fn len(&self) -> usize {
        self.materials.len()
    }

    /// True when no material was added.
    pub fn is_empty(&self) -> bool {
        self.materials.is_empty()
    }

    /// The material `id`.
    pub fn material(&self, id: MaterialId) -> &Material {
        &self.materials[id.0 as usize]
    }

    /// Adds a material after checking its elastic properties.
    pub fn add(&mut self, m: Material) -> Result<MaterialId, DemError> {
        if !YOUNG.contains(m.young) {
            return Err(DemError::InvalidMaterial {
                name: m.name,
                field: "young",
                value: m.young,
                expected: YOUNG.text,
            });
        }
        if !POISSON.contains(m.poisson) {
            return Err(DemError::InvalidMaterial {
                name: m.name,
                field: "poisson",
                value: m.poisson,
                expected: POISSON.text,
            });
        }
        let n_old = self.materials.len();
        let n = n_old + 1;
        let mut inter = vec![None; n * n];
        let mut coeffs = vec![PairCoeffs::default(); n * n];
        for i in 0..n_old {
            for j in 0..n_old {
                inter[i * n + j] = self.interactions[i * n_old + j];
                coeffs[i * n + j] = self.coeffs[i * n_old + j];
            }
        }
        self.materials.push(m);
        self.interactions = inter;
        self.coeffs = coeffs;
        Ok(MaterialId(n_old as u32))
    }

    /// Sets the interaction of materials `a` and `b` (symmetric).
    pub fn set_interaction(
        &mut self,
        a: MaterialId,
        b: MaterialId,
        it: Interaction,
    ) -> Result<(), DemError> {
        let n = self.materials.len();
        let (ai, bi) = (a.0 as usize, b.0 as usize);
        if ai >= n || bi >= n {
            return Err(DemError::UnknownMaterial(a.0.max(b.0)));
        }
        let pair = format!("{}–{}", self.materials[ai].name, self.materials[bi].name);
        if !RESTITUTION.contains(it.restitution) {
            return Err(DemError::InvalidInteraction {
                pair,
                field: "restitution",
                value: it.restitution,
                expected: RESTITUTION.text,
            });
        }
        if !FRICTION.contains(it.friction) {
            return Err(DemError::InvalidInteraction {
                pair,
                field: "friction",
                value: it.friction,
                expected: FRICTION.text,
            });
        }
        if !FRICTION.contains(it.rolling_friction) {
            return Err(DemError::InvalidInteraction {
                pair,
                field: "rolling_friction",
                value: it.rolling_friction,
                expected: FRICTION.text,
            });
        }
        if !ENERGY_DENSITY.contains(it.cohesion_energy_density) {
            return Err(DemError::InvalidInteraction {
                pair,
                field: "cohesion_energy_density",
                value: it.cohesion_energy_density,
                expected: ENERGY_DENSITY.text,
            });
        }
        let c = PairCoeffs::new(&self.materials[ai], &self.materials[bi], &it);
        for (x, y) in [(ai, bi), (bi, ai)] {
            self.interactions[x * n + y] = Some(it);
            self.coeffs[x * n + y] = c;
        }
        Ok(())
    }

    /// The interaction of `a` and `b`, if set.
    pub fn interaction(&self, a: MaterialId, b: MaterialId) -> Option<Interaction> {
        let n = self.materials.len();
        self.interactions
            .get(a.0 as usize * n + b.0 as usize)
            .copied()
            .flatten()
    }

    /// Precomputed coefficients for `a`, `b` (zero when the pair was never set).
    #[inline]
    pub fn coeffs(&self, a: u32, b: u32) -> &PairCoeffs {
        &self.coeffs[a as usize * self.materials.len() + b as usize]
    }

    /// Checks that the pair `a`, `b` has an interaction.
    pub fn require(&self, a: MaterialId, b: MaterialId) -> Result<(), DemError> {
        if self.interaction(a, b).is_none() {
            return Err(DemError::MissingInteraction {
                a: self.materials[a.0 as usize].name.clone(),
                b: self.materials[b.0 as usize].name.clone(),
            });
        }
        Ok(())
    }
}
