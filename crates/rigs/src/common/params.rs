//! The DEM parameter set every rig reads ([`Params`]).

use std::collections::BTreeMap;

use demflow_dem::Interaction;
use demflow_engine_api::{EngineError, MaterialState, ParamSet, params};

/// Every canonical parameter the rigs read, by value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Young's modulus of the particle [Pa].
    pub e_particle: f64,
    /// Young's modulus of the walls [Pa].
    pub e_wall: f64,
    /// Poisson's ratio of the particle.
    pub nu_particle: f64,
    /// Poisson's ratio of the walls.
    pub nu_wall: f64,
    /// Restitution particle–particle.
    pub e_pp: f64,
    /// Restitution particle–wall.
    pub e_pw: f64,
    /// Sliding friction particle–wall.
    pub mu_pw_s: f64,
    /// Rolling friction particle–wall.
    pub mu_pw_r: f64,
    /// Sliding friction particle–particle.
    pub mu_pp_s: f64,
    /// Rolling friction particle–particle.
    pub mu_pp_r: f64,
    /// Particle density [kg/m³].
    pub rho_p: f64,
    /// Adhesion energy density particle–wall [J/m³] (0 when dry).
    pub ed_a: f64,
    /// Cohesion energy density particle–particle [J/m³] (0 when dry).
    pub ed_c: f64,
}

impl Params {
    /// Reads the parameters `used` from `set`; the others take their
    /// default from the parameter table, which the rig does not read (so a
    /// missing unused parameter is no error, a missing used one is). A run
    /// in a state that ignores a parameter (dry: `ed_a`, `ed_c`) takes the
    /// table's `DRY_VALUE` whatever the set says. Every value is then
    /// checked against the table's range: campaign validation decided it
    /// already, so this refuses only a request that bypassed validation.
    pub fn from_set(
        set: &ParamSet,
        used: &[String],
        state: MaterialState,
    ) -> Result<Params, EngineError> {
        let mut p = Params::table_defaults();
        for info in &params::TABLE {
            let value = if !info.used_in(state) {
                params::DRY_VALUE
            } else {
                match set.get(info.name) {
                    Some(v) => *v,
                    None if used.iter().any(|u| u == info.name) => {
                        return Err(EngineError::InvalidParameter {
                            name: info.name.into(),
                            value: f64::NAN,
                            message: "missing from the request but used by this rig".into(),
                        });
                    }
                    None => info.default,
                }
            };
            *p.slot(info.name).expect("every table parameter is a field") = value;
        }
        p.check()?;
        Ok(p)
    }

    /// Every parameter at the table's default.
    fn table_defaults() -> Params {
        let d = |name: &str| params::info(name).map_or(f64::NAN, |p| p.default);
        Params {
            e_particle: d("E_particle"),
            e_wall: d("E_wall"),
            nu_particle: d("nu_particle"),
            nu_wall: d("nu_wall"),
            e_pp: d("e_pp"),
            e_pw: d("e_pw"),
            mu_pw_s: d("mu_pw_s"),
            mu_pw_r: d("mu_pw_r"),
            mu_pp_s: d("mu_pp_s"),
            mu_pp_r: d("mu_pp_r"),
            rho_p: d("rho_p"),
            ed_a: d("ed_a"),
            ed_c: d("ed_c"),
        }
    }

    /// The field of a canonical parameter name.
    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "E_particle" => &mut self.e_particle,
            "E_wall" => &mut self.e_wall,
            "nu_particle" => &mut self.nu_particle,
            "nu_wall" => &mut self.nu_wall,
            "e_pp" => &mut self.e_pp,
            "e_pw" => &mut self.e_pw,
            "mu_pw_s" => &mut self.mu_pw_s,
            "mu_pw_r" => &mut self.mu_pw_r,
            "mu_pp_s" => &mut self.mu_pp_s,
            "mu_pp_r" => &mut self.mu_pp_r,
            "rho_p" => &mut self.rho_p,
            "ed_a" => &mut self.ed_a,
            "ed_c" => &mut self.ed_c,
            _ => return None,
        })
    }

    /// Returns a copy with the named values replaced (e.g. a fill's `fill_params`).
    pub fn with(mut self, values: &BTreeMap<String, f64>) -> Result<Params, EngineError> {
        for (k, v) in values {
            match self.slot(k) {
                Some(slot) => *slot = *v,
                None => {
                    return Err(EngineError::InvalidParameter {
                        name: k.clone(),
                        value: *v,
                        message: "not a canonical parameter".into(),
                    });
                }
            }
        }
        self.check()?;
        Ok(self)
    }

    /// Every value against the parameter table's range.
    fn check(&self) -> Result<(), EngineError> {
        let mut copy = *self;
        for info in &params::TABLE {
            let value = *copy
                .slot(info.name)
                .expect("every table parameter is a field");
            if !info.range.contains(value) {
                return Err(EngineError::InvalidParameter {
                    name: info.name.into(),
                    value,
                    message: format!("expected {}", info.expected()),
                });
            }
        }
        Ok(())
    }

    /// Particle–particle interaction.
    pub fn pp(&self) -> Interaction {
        Interaction {
            restitution: self.e_pp,
            friction: self.mu_pp_s,
            rolling_friction: self.mu_pp_r,
            cohesion_energy_density: self.ed_c,
        }
    }

    /// Particle–wall interaction.
    pub fn pw(&self) -> Interaction {
        Interaction {
            restitution: self.e_pw,
            friction: self.mu_pw_s,
            rolling_friction: self.mu_pw_r,
            cohesion_energy_density: self.ed_a,
        }
    }
}

/// Parameters every particle rig can depend on: all that a run in `state`
/// reads (the parameter table's).
pub fn all_parameters(state: MaterialState) -> Vec<String> {
    params::used_in(state)
}
