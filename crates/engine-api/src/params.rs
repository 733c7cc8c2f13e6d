//! The one table of DEM parameters: canonical name, printed symbol, unit,
//! physical range, default and whether a dry run ignores it.
//!
//! Everything that names, checks or defaults a parameter reads this table:
//! campaign validation (the one place a range is *decided*: a value that
//! passes it runs on every engine), the embedded rigs and the DEM engine's
//! material set-up (which check the same ranges again only to refuse a
//! request that bypassed validation), the dry-run rule, `demflow params`,
//! `demflow rig`'s defaults and the report's symbols. `docs/campaign.md`,
//! "The parameter table", prints it (a test keeps the two equal). The
//! parameter set a request carries ([`ParamSet`]) and the material state
//! that decides which parameters a run reads ([`MaterialState`]) live here
//! with it.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

/// A full DEM parameter set by canonical name.
pub type ParamSet = BTreeMap<String, f64>;

/// Whether the material is dry or moist. Dry runs ignore the parameters the
/// table marks [`ParamInfo::dry_ignored`] (`ed_a`, `ed_c`: the
/// framework keeps them at 0 while the material is dry), so a dry
/// simulation's result cannot depend on them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MaterialState {
    /// No cohesion or adhesion.
    Dry,
    /// SJKR cohesion (`ed_c`) between particles and adhesion (`ed_a`) to walls.
    Moist,
}

/// An interval of the real line whose ends are open or closed; `hi` may be
/// `f64::INFINITY` (then the interval is unbounded above, and only finite
/// values lie in it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub lo: f64,
    /// Whether `lo` itself lies in the range.
    pub lo_closed: bool,
    /// Upper end (`f64::INFINITY`: none).
    pub hi: f64,
    /// Whether `hi` itself lies in the range.
    pub hi_closed: bool,
    /// The range as messages print it (`[0, 0.5)`, `≥ 0`); equal to the
    /// `Display` of the bounds (tested), and a `&'static str` so that the
    /// DEM engine's error type can carry it.
    pub text: &'static str,
}

impl Range {
    /// Whether `value` is finite and lies in the range.
    pub fn contains(&self, value: f64) -> bool {
        value.is_finite()
            && (if self.lo_closed {
                value >= self.lo
            } else {
                value > self.lo
            })
            && (if self.hi_closed {
                value <= self.hi
            } else {
                value < self.hi
            })
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Large bounds in exponent form (5e6, not 5000000), as the
        // literature and LIGGGHTS's messages write them.
        let num = |v: f64| {
            if v.abs() >= 1e5 {
                format!("{v:e}")
            } else {
                format!("{v}")
            }
        };
        if self.hi.is_infinite() {
            let op = if self.lo_closed { "≥" } else { ">" };
            write!(f, "{op} {}", num(self.lo))
        } else {
            let open = if self.lo_closed { '[' } else { '(' };
            let close = if self.hi_closed { ']' } else { ')' };
            write!(f, "{open}{}, {}{close}", num(self.lo), num(self.hi))
        }
    }
}

/// Young's modulus, Pa: LIGGGHTS 3.8 refuses E outside [5e6, 1e9] Pa
/// (`youngsModulus`, unless told otherwise), so a value outside it could
/// not run on both engines; the embedded engine refuses the same values.
pub const YOUNG: Range = Range {
    lo: 5e6,
    lo_closed: true,
    hi: 1e9,
    hi_closed: true,
    text: "[5e6, 1e9]",
};

/// Poisson's ratio: below 0.5 (incompressible) for the contact stiffness to
/// stay finite; auxetic (negative) values are no granular material the
/// framework calibrates, so the range starts at 0.
pub const POISSON: Range = Range {
    lo: 0.0,
    lo_closed: true,
    hi: 0.5,
    hi_closed: false,
    text: "[0, 0.5)",
};

/// Coefficient of restitution: LIGGGHTS 3.8's Hertz damping requires
/// 0.05 < e ≤ 1 (the damping coefficient diverges as e → 0).
pub const RESTITUTION: Range = Range {
    lo: 0.05,
    lo_closed: false,
    hi: 1.0,
    hi_closed: true,
    text: "(0.05, 1]",
};

/// Sliding or rolling friction coefficient: a coefficient of 10 already
/// means an 84° slope, so larger values are typos, not materials.
pub const FRICTION: Range = Range {
    lo: 0.0,
    lo_closed: true,
    hi: 10.0,
    hi_closed: true,
    text: "[0, 10]",
};

/// Particle density, kg/m³: above osmium's 22 600 nothing is a particle.
pub const DENSITY: Range = Range {
    lo: 0.0,
    lo_closed: false,
    hi: 30_000.0,
    hi_closed: false,
    text: "(0, 30000)",
};

/// SJKR cohesion or adhesion energy density, J/m³ (0: none).
pub const ENERGY_DENSITY: Range = Range {
    lo: 0.0,
    lo_closed: true,
    hi: f64::INFINITY,
    hi_closed: false,
    text: "≥ 0",
};

/// One row of the parameter table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamInfo {
    /// Canonical name, as campaigns, `SimRequest::params` and import
    /// files spell it (`mu_pp_s`).
    pub name: &'static str,
    /// Printed symbol (`μ_pp,s`), for the report and tables.
    pub symbol: &'static str,
    /// What it is, in words ("sliding friction, particle–particle").
    pub meaning: &'static str,
    /// What it is, as a noun phrase for messages ("a friction coefficient").
    pub quantity: &'static str,
    /// SI unit (`-` for dimensionless).
    pub unit: &'static str,
    /// Physical range, checked once at campaign validation.
    pub range: Range,
    /// The value `demflow rig` runs with when none is given, and the value
    /// an engine takes for a parameter its rig does not read: the
    /// framework's literature values (E 1e7 Pa, ν_p 0.24, ν_w 0.37), the
    /// iron-ore campaign's published lab values (e_pp 0.61, e_pw 0.56,
    /// μ_pw,r 0.10) and the framework's provisional values for what
    /// calibration decides (frictions 0.5, ρ_p 3609 kg/m³, no cohesion
    /// or adhesion).
    pub default: f64,
    /// Dry runs ignore it: a dry simulation neither reads it nor is keyed
    /// by it, and engines see [`DRY_VALUE`] instead.
    pub dry_ignored: bool,
}

/// The value a dry run uses for every [`ParamInfo::dry_ignored`]
/// parameter: the framework keeps cohesion and adhesion at 0 while the
/// material is dry.
pub const DRY_VALUE: f64 = 0.0;

#[allow(clippy::too_many_arguments)]
const fn row(
    name: &'static str,
    symbol: &'static str,
    meaning: &'static str,
    quantity: &'static str,
    unit: &'static str,
    range: Range,
    default: f64,
    dry_ignored: bool,
) -> ParamInfo {
    ParamInfo {
        name,
        symbol,
        meaning,
        quantity,
        unit,
        range,
        default,
        dry_ignored,
    }
}

/// Every DEM parameter, in the order of the framework's parameter table.
pub const TABLE: [ParamInfo; 13] = [
    row(
        "E_particle",
        "E_p",
        "Young's modulus, particle",
        "a Young's modulus",
        "Pa",
        YOUNG,
        1.0e7,
        false,
    ),
    row(
        "E_wall",
        "E_w",
        "Young's modulus, wall",
        "a Young's modulus",
        "Pa",
        YOUNG,
        1.0e7,
        false,
    ),
    row(
        "nu_particle",
        "ν_p",
        "Poisson's ratio, particle",
        "a Poisson's ratio",
        "-",
        POISSON,
        0.24,
        false,
    ),
    row(
        "nu_wall",
        "ν_w",
        "Poisson's ratio, wall",
        "a Poisson's ratio",
        "-",
        POISSON,
        0.37,
        false,
    ),
    row(
        "e_pp",
        "e_pp",
        "restitution, particle–particle",
        "a coefficient of restitution",
        "-",
        RESTITUTION,
        0.61,
        false,
    ),
    row(
        "e_pw",
        "e_pw",
        "restitution, particle–wall",
        "a coefficient of restitution",
        "-",
        RESTITUTION,
        0.56,
        false,
    ),
    row(
        "mu_pw_s",
        "μ_pw,s",
        "sliding friction, particle–wall",
        "a friction coefficient",
        "-",
        FRICTION,
        0.5,
        false,
    ),
    row(
        "mu_pw_r",
        "μ_pw,r",
        "rolling friction, particle–wall",
        "a friction coefficient",
        "-",
        FRICTION,
        0.10,
        false,
    ),
    row(
        "mu_pp_s",
        "μ_pp,s",
        "sliding friction, particle–particle",
        "a friction coefficient",
        "-",
        FRICTION,
        0.5,
        false,
    ),
    row(
        "mu_pp_r",
        "μ_pp,r",
        "rolling friction, particle–particle",
        "a friction coefficient",
        "-",
        FRICTION,
        0.5,
        false,
    ),
    row(
        "rho_p",
        "ρ_p",
        "particle density",
        "a particle density",
        "kg/m³",
        DENSITY,
        3609.0,
        false,
    ),
    row(
        "ed_a",
        "ED_a",
        "adhesion energy density, particle–wall (SJKR)",
        "an energy density",
        "J/m³",
        ENERGY_DENSITY,
        0.0,
        true,
    ),
    row(
        "ed_c",
        "ED_c",
        "cohesion energy density, particle–particle (SJKR)",
        "an energy density",
        "J/m³",
        ENERGY_DENSITY,
        0.0,
        true,
    ),
];

/// The canonical names of [`TABLE`], in its order.
pub const NAMES: [&str; 13] = {
    let mut names = [""; 13];
    let mut i = 0;
    while i < TABLE.len() {
        names[i] = TABLE[i].name;
        i += 1;
    }
    names
};

/// The row of a canonical parameter name.
pub fn info(name: &str) -> Option<&'static ParamInfo> {
    TABLE.iter().find(|p| p.name == name)
}

impl ParamInfo {
    /// Whether a run in `state` reads this parameter at all.
    pub fn used_in(&self, state: MaterialState) -> bool {
        state == MaterialState::Moist || !self.dry_ignored
    }

    /// Checks `value` against the range; the message says what is expected
    /// (`0.04 is outside the physical range: expected a coefficient of
    /// restitution in (0.05, 1]`).
    pub fn check(&self, value: f64) -> Result<(), String> {
        if !value.is_finite() {
            return Err(format!("{value} is not a finite number"));
        }
        if self.range.contains(value) {
            Ok(())
        } else {
            Err(format!(
                "{value} is outside the physical range: expected {}",
                self.expected()
            ))
        }
    }

    /// The range in words: `a Poisson's ratio in [0, 0.5)`,
    /// `an energy density ≥ 0 J/m³`.
    pub fn expected(&self) -> String {
        let unit = if self.unit == "-" {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        if self.range.hi.is_infinite() {
            format!("{} {}{unit}", self.quantity, self.range.text)
        } else {
            format!("{} in {}{unit}", self.quantity, self.range.text)
        }
    }
}

/// Checks a named value: an unknown name or a value outside its range is an
/// error whose message says what is expected.
pub fn check(name: &str, value: f64) -> Result<(), String> {
    match info(name) {
        Some(p) => p.check(value),
        None => Err(format!("unknown parameter (known: {})", NAMES.join(", "))),
    }
}

/// The parameters a run in `state` can read, by name, in table order (a dry
/// run reads none of the [`ParamInfo::dry_ignored`] ones).
pub fn used_in(state: MaterialState) -> Vec<String> {
    TABLE
        .iter()
        .filter(|p| p.used_in(state))
        .map(|p| p.name.to_string())
        .collect()
}

/// Every parameter at its [`ParamInfo::default`].
pub fn defaults() -> ParamSet {
    TABLE
        .iter()
        .map(|p| (p.name.to_string(), p.default))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_texts_are_their_bounds() {
        for r in [
            YOUNG,
            POISSON,
            RESTITUTION,
            FRICTION,
            DENSITY,
            ENERGY_DENSITY,
        ] {
            assert_eq!(r.text, r.to_string());
        }
    }

    #[test]
    fn ranges_have_the_ends_they_say() {
        assert!(POISSON.contains(0.0) && POISSON.contains(0.49) && !POISSON.contains(0.5));
        assert!(!RESTITUTION.contains(0.05) && RESTITUTION.contains(1.0));
        assert!(!RESTITUTION.contains(0.04) && !RESTITUTION.contains(1.0 + 1e-12));
        assert!(YOUNG.contains(5e6) && YOUNG.contains(1e9) && !YOUNG.contains(4.9e6));
        assert!(ENERGY_DENSITY.contains(0.0) && !ENERGY_DENSITY.contains(f64::INFINITY));
        assert!(!DENSITY.contains(0.0) && !FRICTION.contains(f64::NAN));
    }

    #[test]
    fn every_default_lies_in_its_range_and_dry_runs_ignore_only_cohesion() {
        for p in TABLE {
            assert!(p.range.contains(p.default), "{}", p.name);
        }
        let dry: Vec<_> = TABLE
            .iter()
            .filter(|p| p.dry_ignored)
            .map(|p| p.name)
            .collect();
        assert_eq!(dry, ["ed_a", "ed_c"]);
        assert!(ENERGY_DENSITY.contains(DRY_VALUE));
        assert_eq!(used_in(MaterialState::Moist).len(), 13);
        assert_eq!(used_in(MaterialState::Dry).len(), 11);
    }

    #[test]
    fn messages_name_the_range() {
        assert_eq!(
            check("e_pp", 0.04).unwrap_err(),
            "0.04 is outside the physical range: expected a coefficient of restitution in (0.05, 1]"
        );
        assert_eq!(
            check("ed_c", -1.0).unwrap_err(),
            "-1 is outside the physical range: expected an energy density ≥ 0 J/m³"
        );
        assert!(check("nu_particle", 0.49).is_ok());
        assert!(check("nu", 0.3).unwrap_err().contains("known: E_particle"));
    }

    /// `docs/campaign.md` prints this table; a changed range or default
    /// must change the documentation with it.
    #[test]
    fn the_campaign_docs_print_this_table() {
        let doc = include_str!("../../../docs/campaign.md");
        for p in TABLE {
            let dry = if p.dry_ignored { "yes" } else { "no" };
            let line = format!(
                "| `{}` | {} | {} | {} | {} | {} | {} |",
                p.name, p.symbol, p.meaning, p.unit, p.range.text, p.default, dry
            );
            assert!(
                doc.contains(&line),
                "docs/campaign.md lacks the row\n{line}"
            );
        }
    }
}
