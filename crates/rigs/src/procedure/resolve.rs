//! A procedure's values for one run: the scope of settings, particle
//! quantities and derived quantities, and expressions evaluated in it with
//! the field path in every message ([`Resolved`]).

use std::collections::BTreeMap;

use super::*;

/// The values a run works with: the scope (settings, particle quantities,
/// derived quantities) and the evaluation of expressions in it, each error
/// naming its field.
pub struct Resolved {
    /// Every name and its value.
    pub scope: Scope,
}

impl Resolved {
    /// The scope of a run: the settings' values (`Settings::values`: this
    /// module sits below `settings.rs`, which parses the procedure), the
    /// particle quantities, then the derived quantities of `procedure`.
    pub fn new(
        procedure: &Procedure,
        settings: &BTreeMap<String, serde_json::Value>,
        particle: &[(&str, f64)],
    ) -> Result<Resolved, Problem> {
        let mut scope = Scope::new();
        for (k, v) in settings {
            let value = match v {
                serde_json::Value::Number(n) => Value::Num(n.as_f64().unwrap_or(f64::NAN)),
                serde_json::Value::String(s) => Value::Str(s.clone()),
                serde_json::Value::Bool(b) => Value::Bool(*b),
                // Parameter maps are not readable from expressions.
                _ => continue,
            };
            scope.insert(k.clone(), value);
        }
        for (k, v) in particle {
            scope.insert((*k).to_string(), Value::Num(*v));
        }
        expr::evaluate_derived(&procedure.derived, &mut scope)
            .map_err(|(name, m)| problem(format!("procedure.derived.{name}"), m))?;
        Ok(Resolved { scope })
    }

    /// A finite number.
    pub fn num(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        e.number(&self.scope).map_err(|m| problem(field, m))
    }

    /// A finite number > 0.
    pub fn positive(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        let x = self.num(e, field)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a value > 0"),
            ))
        }
    }

    /// A finite number ≥ 0.
    pub fn non_negative(&self, e: &Expr, field: &str) -> Result<f64, Problem> {
        let x = self.num(e, field)?;
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a value ≥ 0"),
            ))
        }
    }

    /// A whole number ≥ `min` (a count of facets, clumps).
    pub fn count(&self, e: &Expr, field: &str, min: usize) -> Result<usize, Problem> {
        let x = self.num(e, field)?;
        if x.fract() == 0.0 && x >= min as f64 && x < 1e12 {
            Ok(x as usize)
        } else {
            Err(problem(
                field,
                format!("`{e}` is {x}; expected a whole number ≥ {min} (use ceil() or round())"),
            ))
        }
    }

    /// A point or vector.
    pub fn vec3(&self, v: &Vec3Expr, field: &str) -> Result<[f64; 3], Problem> {
        Ok([
            self.num(&v[0], &format!("{field}[0]"))?,
            self.num(&v[1], &format!("{field}[1]"))?,
            self.num(&v[2], &format!("{field}[2]"))?,
        ])
    }

    /// A run step's settling criterion, (threshold per clump \[J\],
    /// earliest end \[s\]), when it has one.
    pub fn settle(&self, r: &RunStep, at: &str) -> Result<Option<(f64, f64)>, Problem> {
        let Some(st) = &r.settle else {
            return Ok(None);
        };
        Ok(Some((
            self.non_negative(&st.ke_per_clump, &format!("{at}.run.settle.ke_per_clump"))?,
            self.non_negative(&st.min_time, &format!("{at}.run.settle.min_time"))?,
        )))
    }

    /// A sampling run step's interval in steps of `dt` (both engines sample
    /// after every this many steps of the step's own).
    pub fn sample_steps(&self, r: &RunStep, at: &str, dt: f64) -> Result<u64, Problem> {
        let e = r.sample_every.as_ref().ok_or_else(|| {
            problem(
                format!("{at}.run.sample_every"),
                "a sampling step needs `sample_every`",
            )
        })?;
        let every_s = self.positive(e, &format!("{at}.run.sample_every"))?;
        Ok(((every_s / dt).round() as u64).max(1))
    }

    /// An ascending pair.
    pub fn range(&self, v: &[Expr; 2], field: &str) -> Result<[f64; 2], Problem> {
        let a = self.num(&v[0], &format!("{field}[0]"))?;
        let b = self.num(&v[1], &format!("{field}[1]"))?;
        if a < b {
            Ok([a, b])
        } else {
            Err(problem(
                field,
                format!("[{a}, {b}]: expected the smaller value first"),
            ))
        }
    }
}
