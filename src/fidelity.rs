//! Fidelity ladders: what a rig shortcut costs and what it biases.
//!
//! A quick preset trades fidelity for cost (a faster lift, a smaller pipe,
//! a shallower cup). `demflow fidelity` measures that trade on one rig at one
//! parameter point: every rung of a ladder of one setting's values runs with
//! the same seeds, and each rung's response is compared with the
//! lab-faithful rung (the value the `full` preset uses). This module is the
//! pure part: the statistics of a ladder from its runs; running them is the
//! CLI's (`src/fidelity_cmd.rs`).
//!
//! A rung is *within* when, for every response, its mean differs from the
//! lab-faithful rung's mean by no more than the tolerance: the lab's
//! uncertainty of that response when the user states one (`--tolerance
//! RESPONSE=U`), otherwise the lab-faithful rung's own seed scatter (the
//! sample standard deviation of its runs: a bias smaller than the scatter
//! of one simulation is invisible to a calibration that runs each point
//! once). Without a stated tolerance the scatter needs at least two seeds;
//! with one seed the ladder refuses to judge rather than call every rung
//! within a zero scatter.

use std::collections::BTreeMap;

use serde::Serialize;

/// One run of one rung.
#[derive(Debug, Clone)]
pub struct RungRun {
    /// Responses by canonical name.
    pub responses: BTreeMap<String, f64>,
    /// CPU seconds (user + system, all threads and child processes).
    pub cpu_seconds: f64,
    /// Wall-clock seconds.
    pub wall_seconds: f64,
}

/// Mean and scatter of one response over a rung's seeds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ResponseStats {
    /// Each seed's value, in seed order.
    pub values: Vec<f64>,
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation over seeds (`None` for a single seed).
    pub scatter: Option<f64>,
    /// Mean minus the lab-faithful rung's mean.
    pub bias: f64,
    /// Standard error of `bias` (`None` unless both rungs have ≥ 2 seeds).
    pub bias_se: Option<f64>,
    /// The tolerance this response was judged against, and where it came
    /// from (`lab` or `scatter`).
    pub tolerance: Option<f64>,
}

/// One rung of a ladder, summarised.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Rung {
    /// The setting's value at this rung.
    pub value: serde_json::Value,
    /// Seeds run.
    pub seeds: usize,
    /// Per response.
    pub responses: BTreeMap<String, ResponseStats>,
    /// Mean CPU seconds per run.
    pub cpu_seconds: f64,
    /// Mean wall seconds per run.
    pub wall_seconds: f64,
    /// `cpu_seconds` over the lab-faithful rung's.
    pub cost_ratio: f64,
    /// Every response within its tolerance of the lab-faithful rung.
    pub within: bool,
}

/// A measured ladder.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Ladder {
    /// The setting varied.
    pub setting: String,
    /// Its unit.
    pub unit: String,
    /// Index of the lab-faithful rung.
    pub reference: usize,
    /// Where each response's tolerance comes from: `lab` (stated) or
    /// `scatter` (the lab-faithful rung's seed scatter).
    pub tolerance_source: BTreeMap<String, String>,
    /// The rungs, in the order given.
    pub rungs: Vec<Rung>,
    /// The cheapest rung that is within (by CPU seconds), if any.
    pub cheapest_within: Option<usize>,
}

/// Summarise a ladder. `runs[i]` are rung `i`'s runs (same seeds on every
/// rung); `tolerance` the stated lab uncertainties by response.
pub fn summarise(
    setting: &str,
    unit: &str,
    values: &[serde_json::Value],
    reference: usize,
    runs: &[Vec<RungRun>],
    tolerance: &BTreeMap<String, f64>,
) -> Result<Ladder, String> {
    assert_eq!(values.len(), runs.len(), "one run list per rung");
    assert!(reference < runs.len(), "reference rung in range");
    let reference_runs = &runs[reference];
    let responses: Vec<String> = reference_runs
        .first()
        .ok_or("the lab-faithful rung has no runs")?
        .responses
        .keys()
        .cloned()
        .collect();
    for u in tolerance.keys() {
        if !responses.contains(u) {
            return Err(format!(
                "--tolerance {u}: the rig reports no response `{u}` (it reports {})",
                responses.join(", ")
            ));
        }
    }
    let series = |rs: &[RungRun], r: &str| -> Result<Vec<f64>, String> {
        rs.iter()
            .map(|run| {
                run.responses
                    .get(r)
                    .copied()
                    .ok_or_else(|| format!("a run did not report `{r}`"))
            })
            .collect()
    };
    let mut tolerance_of = BTreeMap::new();
    let mut tolerance_source = BTreeMap::new();
    for r in &responses {
        let (t, src) = match tolerance.get(r) {
            Some(&u) => (u, "lab"),
            None => {
                let ref_values = series(reference_runs, r)?;
                let s = sample_sd(&ref_values).ok_or_else(|| {
                    format!(
                        "response `{r}`: one seed gives no seed scatter to judge a rung by; \
                         run --seeds 2 or more, or state the lab uncertainty with \
                         --tolerance {r}=U"
                    )
                })?;
                (s, "scatter")
            }
        };
        tolerance_of.insert(r.clone(), t);
        tolerance_source.insert(r.clone(), src.to_string());
    }
    let mean_cost =
        |rs: &[RungRun], f: fn(&RungRun) -> f64| rs.iter().map(f).sum::<f64>() / rs.len() as f64;
    let reference_cpu = mean_cost(reference_runs, |r| r.cpu_seconds);
    let mut rungs = Vec::with_capacity(runs.len());
    for (value, rs) in values.iter().zip(runs) {
        if rs.is_empty() {
            return Err(format!("rung {value} has no runs"));
        }
        let mut stats = BTreeMap::new();
        let mut within = true;
        for r in &responses {
            let v = series(rs, r)?;
            let rv = series(reference_runs, r)?;
            let mean = mean(&v);
            let bias = mean - self::mean(&rv);
            let bias_se = match (sample_sd(&v), sample_sd(&rv)) {
                (Some(a), Some(b)) => {
                    Some((a * a / v.len() as f64 + b * b / rv.len() as f64).sqrt())
                }
                _ => None,
            };
            let tol = tolerance_of[r];
            within &= bias.abs() <= tol;
            stats.insert(
                r.clone(),
                ResponseStats {
                    scatter: sample_sd(&v),
                    values: v,
                    mean,
                    bias,
                    bias_se,
                    tolerance: Some(tol),
                },
            );
        }
        let cpu = mean_cost(rs, |r| r.cpu_seconds);
        rungs.push(Rung {
            value: value.clone(),
            seeds: rs.len(),
            responses: stats,
            cpu_seconds: cpu,
            wall_seconds: mean_cost(rs, |r| r.wall_seconds),
            cost_ratio: if reference_cpu > 0.0 {
                cpu / reference_cpu
            } else {
                f64::NAN
            },
            within,
        });
    }
    let cheapest_within = rungs
        .iter()
        .enumerate()
        .filter(|(_, r)| r.within)
        .min_by(|a, b| a.1.cpu_seconds.total_cmp(&b.1.cpu_seconds))
        .map(|(i, _)| i);
    Ok(Ladder {
        setting: setting.into(),
        unit: unit.into(),
        reference,
        tolerance_source,
        rungs,
        cheapest_within,
    })
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Sample standard deviation (n − 1), `None` below two values.
fn sample_sd(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let m = mean(v);
    Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn run(angle: f64, cpu: f64) -> RungRun {
        RungRun {
            responses: BTreeMap::from([("angle".to_string(), angle)]),
            cpu_seconds: cpu,
            wall_seconds: cpu,
        }
    }

    fn ladder(tol: &[(&str, f64)]) -> Result<Ladder, String> {
        // Rung 0 is lab-faithful (30 ± 1 over seeds), rung 1 is cheaper
        // and biased by +0.5 (inside the scatter of 1), rung 2 is cheapest
        // and biased by +3 (outside).
        let runs = vec![
            vec![run(29.0, 100.0), run(31.0, 100.0)],
            vec![run(29.5, 40.0), run(31.5, 40.0)],
            vec![run(32.0, 10.0), run(34.0, 10.0)],
        ];
        let tol = tol.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        summarise(
            "lift_speed",
            "m/s",
            &[json!(0.005), json!(0.01), json!(0.03)],
            0,
            &runs,
            &tol,
        )
    }

    #[test]
    fn the_cheapest_rung_within_the_reference_scatter_is_flagged() {
        let l = ladder(&[]).unwrap();
        // Scatter of (29, 31): sd = √2.
        let s = 2f64.sqrt();
        assert_eq!(l.rungs[0].responses["angle"].scatter, Some(s));
        assert_eq!(l.tolerance_source["angle"], "scatter");
        assert!(l.rungs[0].within && l.rungs[1].within && !l.rungs[2].within);
        assert_eq!(l.cheapest_within, Some(1));
        assert_eq!(l.rungs[1].cost_ratio, 0.4);
        assert!((l.rungs[2].responses["angle"].bias - 3.0).abs() < 1e-12);
        // SE of a difference of two 2-seed means with sd √2 each: √(1 + 1).
        let se = l.rungs[2].responses["angle"].bias_se.unwrap();
        assert!((se - s).abs() < 1e-12);
    }

    #[test]
    fn a_stated_lab_uncertainty_replaces_the_scatter() {
        let l = ladder(&[("angle", 3.5)]).unwrap();
        assert_eq!(l.tolerance_source["angle"], "lab");
        assert_eq!(l.cheapest_within, Some(2));
        let l = ladder(&[("angle", 0.1)]).unwrap();
        assert_eq!(l.cheapest_within, Some(0), "only the reference itself");
    }

    #[test]
    fn one_seed_without_a_tolerance_is_refused_and_unknown_responses_named() {
        let runs = vec![vec![run(30.0, 1.0)], vec![run(30.2, 0.5)]];
        let e = summarise("s", "-", &[json!(1), json!(2)], 0, &runs, &BTreeMap::new()).unwrap_err();
        assert!(
            e.contains("--seeds 2") && e.contains("--tolerance angle=U"),
            "{e}"
        );
        let tol = BTreeMap::from([("nope".to_string(), 1.0)]);
        let e = summarise("s", "-", &[json!(1), json!(2)], 0, &runs, &tol).unwrap_err();
        assert!(e.contains("no response `nope`"), "{e}");
        let tol = BTreeMap::from([("angle".to_string(), 0.5)]);
        let l = summarise("s", "-", &[json!(1), json!(2)], 0, &runs, &tol).unwrap();
        assert_eq!(l.cheapest_within, Some(1));
        assert_eq!(l.rungs[1].responses["angle"].bias_se, None);
    }
}
