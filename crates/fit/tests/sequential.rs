//! Issue 15 acceptance: sequential designs that stop at a stated precision.
//!
//! Each test repeats a synthetic calibration R = 200 times with fixed seeds:
//! known true responses, Gaussian seed noise of known σ at every run, a lab
//! target drawn around the true response at the true parameter. Two ways to
//! reach the same goal σ are compared on the same noise model:
//!
//! * sequential: [`plan_round_1d`] / [`plan_round_pair`] choose each batch
//!   (batch 4 points) by expected variance reduction and stop at the goal;
//! * naive: replicate the whole initial design, one full replicate per round,
//!   until the same delta-method σ (same noise estimate) reaches the goal.
//!
//! Both counts are printed (`cargo test -p demflow-fit --test sequential --
//! --nocapture`) and recorded in docs/PERFORMANCE.md. Coverage is that of
//! the interval the fit node reports at the stop (1-D: the consistent set
//! of `interval_1d_with`; pair: the Monte Carlo percentiles), with the
//! pure-error noise. (The delta-method interval of [`precision_1d`], which
//! the stop rule uses, covers 96 % on a fixed design, but optional stopping
//! on a σ that depends on the fitted slope pulls it to ~90 %: it decides
//! when to stop, it is not the reported interval.) A correct
//! 95 % interval covers the truth in a fraction p̂ with binomial sd
//! √(0.95·0.05/200) = 1.54 %, so the band 92–98 % is ±1.95 sd; the seeds are
//! fixed, so the test is deterministic, and a method with true coverage 90 %
//! or 99 % lies ≥ 3 sd outside it.

use demflow_fit::sequential::{
    Goal, SequentialOptions, Stop, noise_of, noise_of_surface, plan_round_1d, plan_round_pair,
    precision_1d, precision_pair, replicate_design, with_noise, with_noise_surface,
};
use demflow_fit::uncertainty::{
    MonteCarloOptions, PairLabels, PairOptions, interval_1d, pair_monte_carlo,
};
use demflow_fit::{central_composite, fit_polynomial, fit_surface2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const R: usize = 200;
/// Batch 4, a 1/20 grid, and `remaining` points left in the budget.
fn opts(remaining: usize) -> SequentialOptions {
    SequentialOptions {
        batch: 4,
        grid: 20,
        remaining,
    }
}
const BATCH: usize = 4;

// ------------------------------------------------------------------ 1-D ---

/// Seed noise 2°, slope 0.05°/(kJ/m³) = 5e-5 °/(J/m³), truth ED_c = 60 kJ/m³
/// (off the design centre, where replicating the whole design wastes runs),
/// lab σ 0.1° (lab part alone 2 kJ/m³, below the 5 kJ/m³ goal).
const NOISE: f64 = 2.0;
const SLOPE: f64 = 5e-5;
const TRUTH: f64 = 60_000.0;
const LAB_SIGMA: f64 = 0.1;
const GOAL: f64 = 5_000.0;
const LEVELS: [f64; 5] = [0.0, 20_000.0, 40_000.0, 60_000.0, 80_000.0];
/// Budget per replication: far above what either method needs on average.
const BUDGET_1D: usize = 400;

fn f1(x: f64) -> f64 {
    20.0 + SLOPE * x
}

struct Outcome {
    sims: usize,
    reached: bool,
    /// Per calibrated parameter: its 95 % interval contains the truth.
    covered: [bool; 2],
}

fn sequential_1d(rng: &mut ChaCha8Rng, target: f64) -> Outcome {
    let noise = Normal::new(0.0, NOISE).unwrap();
    let mut x: Vec<f64> = LEVELS.to_vec();
    let mut y: Vec<f64> = x.iter().map(|&v| f1(v) + noise.sample(rng)).collect();
    loop {
        let r = match plan_round_1d(
            &x,
            &y,
            1,
            (target, LAB_SIGMA),
            0.0,
            80_000.0,
            Goal::Absolute(GOAL),
            opts(BUDGET_1D.saturating_sub(x.len())),
        ) {
            Ok(r) => r,
            // A noisy initial line may miss the target inside the range:
            // firm up the whole design first (what the planner node does).
            Err(_) => {
                let pts: Vec<Vec<f64>> = x.iter().map(|v| vec![*v]).collect();
                for a in replicate_design(&pts, &[0.0], &[80_000.0], BATCH) {
                    x.push(a.x[0]);
                    y.push(f1(a.x[0]) + noise.sample(rng));
                }
                continue;
            }
        };
        if r.stop.is_some() || x.len() >= BUDGET_1D {
            assert!(!matches!(r.stop, Some(Stop::LabLimited { .. })));
            return Outcome {
                sims: x.len(),
                reached: r.stop == Some(Stop::TargetReached),
                covered: [reported_covers(&x, &y, target); 2],
            };
        }
        assert!(!r.additions.is_empty());
        for a in r.additions.iter().take(BUDGET_1D - x.len()) {
            x.push(a.x[0]);
            y.push(f1(a.x[0]) + noise.sample(rng));
        }
    }
}

/// Whether the 1-D stage's reported 95 % interval (the fit node's: the x
/// whose fitted response is consistent with the target, pure-error noise)
/// contains the truth.
fn reported_covers(x: &[f64], y: &[f64], target: f64) -> bool {
    let raw = fit_polynomial(x, y, 1).unwrap();
    let fit = with_noise(&raw, &noise_of(&raw));
    // The interval ends do not depend on the Monte Carlo check; 20 draws
    // keep it cheap.
    let mc = MonteCarloOptions {
        draws: 20,
        seed: 15,
    };
    match interval_1d(&fit, target, LAB_SIGMA, 0.0, 80_000.0, mc) {
        Ok(iv) => iv.lo95 <= TRUTH && TRUTH <= iv.hi95,
        Err(_) => false,
    }
}

fn naive_1d(rng: &mut ChaCha8Rng, target: f64) -> Outcome {
    let noise = Normal::new(0.0, NOISE).unwrap();
    let mut x = Vec::new();
    let mut y = Vec::new();
    loop {
        for &v in &LEVELS {
            x.push(v);
            y.push(f1(v) + noise.sample(rng));
        }
        let raw = fit_polynomial(&x, &y, 1).unwrap();
        let fit = with_noise(&raw, &noise_of(&raw));
        // A noisy line may miss the target: replicate again.
        let Ok(p) = precision_1d(&fit, target, LAB_SIGMA, 0.0, 80_000.0) else {
            continue;
        };
        if p.sigma[0] <= GOAL || x.len() >= BUDGET_1D {
            return Outcome {
                sims: x.len(),
                reached: p.sigma[0] <= GOAL,
                covered: [reported_covers(&x, &y, target); 2],
            };
        }
    }
}

/// Mean simulations of both methods and the sequential coverage per parameter.
fn summarise(name: &str, seq: &[Outcome], naive: &[Outcome]) -> (f64, f64, [f64; 2]) {
    let mean = |o: &[Outcome]| o.iter().map(|o| o.sims as f64).sum::<f64>() / o.len() as f64;
    let cov =
        |o: &[Outcome], k: usize| o.iter().filter(|o| o.covered[k]).count() as f64 / o.len() as f64;
    let reached = seq.iter().filter(|o| o.reached).count();
    let (ms, mn) = (mean(seq), mean(naive));
    eprintln!(
        "{name}: over {R} replications sequential used {ms:.1} simulations on average \
         (reached the goal in {reached}), replicating the whole design {mn:.1}; 95 % coverage \
         sequential {:.1} % / {:.1} %, naive {:.1} % / {:.1} % (per parameter)",
        100.0 * cov(seq, 0),
        100.0 * cov(seq, 1),
        100.0 * cov(naive, 0),
        100.0 * cov(naive, 1)
    );
    (ms, mn, [cov(seq, 0), cov(seq, 1)])
}

#[test]
fn one_dimensional_stage_reaches_goal_with_fewer_runs_and_covers() {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let lab = Normal::new(f1(TRUTH), LAB_SIGMA).unwrap();
    let mut seq = Vec::new();
    let mut naive = Vec::new();
    for _ in 0..R {
        let t = lab.sample(&mut rng);
        seq.push(sequential_1d(&mut rng, t));
        naive.push(naive_1d(&mut rng, t));
    }
    let (ms, mn, cov) = summarise("1-D", &seq, &naive);
    assert!(
        seq.iter().all(|o| o.reached),
        "every replication reaches the goal within the budget"
    );
    assert!(ms < mn, "sequential {ms} vs naive {mn}");
    assert!((0.92..=0.98).contains(&cov[0]), "coverage {cov:?}");
}

// ----------------------------------------------------------------- pair ---

/// Two responses whose gradients (so their target contours) are 20° apart,
/// 20° of response over a unit change of the coded variables, seed noise
/// 2° each, lab σ 0.2° each; truth off the design centre.
const LO: [f64; 2] = [0.3, 0.3];
const HI: [f64; 2] = [0.7, 0.7];
const THETA: [f64; 2] = [30.0, 50.0];
const TRUTH2: [f64; 2] = [0.55, 0.45];
const LAB2: f64 = 0.2;
const GOAL2: f64 = 0.03;
const BUDGET_PAIR: usize = 400;

fn f2(i: usize, x: [f64; 2]) -> f64 {
    let t = THETA[i].to_radians();
    // Coded units: ±1 at the factorial levels 0.3 / 0.7.
    let u = [(x[0] - 0.5) / 0.2, (x[1] - 0.5) / 0.2];
    30.0 + 5.0 * i as f64 + 20.0 * 0.5 * (t.cos() * u[0] + t.sin() * u[1])
}

fn box_of(design: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let lo = [0, 1].map(|k| design.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1].map(|k| {
        design
            .iter()
            .map(|p| p[k])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    (lo, hi)
}

fn sequential_pair(rng: &mut ChaCha8Rng, t: [f64; 2]) -> Outcome {
    let noise = Normal::new(0.0, NOISE).unwrap();
    let design = central_composite(LO, HI, None);
    let (lo, hi) = box_of(&design);
    let mut x = design.clone();
    let mut y: [Vec<f64>; 2] =
        [0, 1].map(|i| x.iter().map(|&p| f2(i, p) + noise.sample(rng)).collect());
    loop {
        let r = plan_round_pair(
            &x,
            [&y[0], &y[1]],
            [(t[0], LAB2), (t[1], LAB2)],
            lo,
            hi,
            [Goal::Absolute(GOAL2); 2],
            opts(BUDGET_PAIR.saturating_sub(2 * x.len()) / 2),
        );
        let r = match r {
            Ok(r) => r,
            Err(_) if 2 * x.len() < BUDGET_PAIR => {
                let pts: Vec<Vec<f64>> = x.iter().map(|v| v.to_vec()).collect();
                for a in replicate_design(&pts, &lo, &hi, BATCH) {
                    let p = [a.x[0], a.x[1]];
                    x.push(p);
                    for i in 0..2 {
                        y[i].push(f2(i, p) + noise.sample(rng));
                    }
                }
                continue;
            }
            // Still no solution at the budget: count it uncovered.
            Err(_) => {
                return Outcome {
                    sims: 2 * x.len(),
                    reached: false,
                    covered: [false; 2],
                };
            }
        };
        if r.stop.is_some() || 2 * x.len() >= BUDGET_PAIR {
            return Outcome {
                sims: 2 * x.len(),
                reached: r.stop == Some(Stop::TargetReached),
                covered: mc_covers(&x, &y, t, lo, hi),
            };
        }
        for a in &r.additions {
            let p = [a.x[0], a.x[1]];
            x.push(p);
            for i in 0..2 {
                y[i].push(f2(i, p) + noise.sample(rng));
            }
        }
    }
}

/// Whether the pair's reported 95 % interval (the fit node's: Monte Carlo
/// percentiles over targets and surface coefficients, pure-error noise)
/// contains the truth, per parameter. 1000 draws put 25 in each tail.
fn mc_covers(
    x: &[[f64; 2]],
    y: &[Vec<f64>; 2],
    t: [f64; 2],
    lo: [f64; 2],
    hi: [f64; 2],
) -> [bool; 2] {
    let s = [0, 1].map(|i| {
        let raw = fit_surface2(x, &y[i]).unwrap();
        with_noise_surface(&raw, &noise_of_surface(&raw))
    });
    match pair_monte_carlo(
        &s[0],
        t[0],
        LAB2,
        &s[1],
        t[1],
        LAB2,
        lo,
        hi,
        &PairOptions {
            mc: MonteCarloOptions {
                draws: 1000,
                seed: 15,
            },
            labels: PairLabels::default(),
        },
    ) {
        Ok(u) => [0, 1].map(|k| u.lo95[k] <= TRUTH2[k] && TRUTH2[k] <= u.hi95[k]),
        Err(_) => [false; 2],
    }
}

fn naive_pair(rng: &mut ChaCha8Rng, t: [f64; 2]) -> Outcome {
    let noise = Normal::new(0.0, NOISE).unwrap();
    let design = central_composite(LO, HI, None);
    let (lo, hi) = box_of(&design);
    let mut x = Vec::new();
    let mut y: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    loop {
        for &p in &design {
            x.push(p);
            for i in 0..2 {
                y[i].push(f2(i, p) + noise.sample(rng));
            }
        }
        let s = [0, 1].map(|i| {
            let raw = fit_surface2(&x, &y[i]).unwrap();
            with_noise_surface(&raw, &noise_of_surface(&raw))
        });
        let outcome = match precision_pair([&s[0], &s[1]], [(t[0], LAB2), (t[1], LAB2)], lo, hi) {
            Ok((p, _, _)) => Some(p),
            Err(_) => None,
        };
        let done = outcome
            .as_ref()
            .is_some_and(|p| p.sigma.iter().all(|&s| s <= GOAL2));
        if done || 2 * x.len() >= BUDGET_PAIR {
            return Outcome {
                sims: 2 * x.len(),
                reached: done,
                covered: [0, 1].map(|k| {
                    outcome
                        .as_ref()
                        .is_some_and(|p| p.lo95[k] <= TRUTH2[k] && TRUTH2[k] <= p.hi95[k])
                }),
            };
        }
    }
}

#[test]
fn pair_stage_with_contours_20_degrees_apart_reaches_goal_with_fewer_runs_and_covers() {
    let mut rng = ChaCha8Rng::seed_from_u64(1520);
    let mut seq = Vec::new();
    let mut naive = Vec::new();
    for _ in 0..R {
        let t =
            [0, 1].map(|i| f2(i, TRUTH2) + LAB2 * Normal::new(0.0, 1.0).unwrap().sample(&mut rng));
        seq.push(sequential_pair(&mut rng, t));
        naive.push(naive_pair(&mut rng, t));
    }
    let (ms, mn, cov) = summarise("pair", &seq, &naive);
    let reached = seq.iter().filter(|o| o.reached).count();
    assert!(reached >= R * 98 / 100, "{reached} of {R} reached the goal");
    assert!(ms < mn, "sequential {ms} vs naive {mn}");
    for c in cov {
        assert!((0.92..=0.98).contains(&c), "coverage {cov:?}");
    }
}
