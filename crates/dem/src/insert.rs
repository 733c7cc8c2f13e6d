//! Random, non-overlapping insertion of bodies into a region, all at once or
//! at a rate, deterministic for a given seed (ChaCha8).
//!
//! Like LIGGGHTS's `insert/rate/region ... overlapcheck yes all_in yes`, each
//! body gets a uniformly random orientation and a uniformly random position
//! such that all of its spheres lie inside the region and none overlaps an
//! existing sphere; a position is retried up to `max_attempts` times. Walls
//! are not checked: keep the region clear of them.

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::clump::{PreparedTemplate, TemplateId};
use crate::math::{Quat, Vec3, qmul, qnormalize, quat_to_mat};

/// A region of space.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Region {
    /// An axis-aligned box.
    Box {
        /// Lower corner.
        min: Vec3,
        /// Upper corner.
        max: Vec3,
    },
    /// A vertical cylinder (axis z) through (`center.x`, `center.y`).
    Cylinder {
        /// Axis position (z ignored).
        center: Vec3,
        /// Radius.
        radius: f64,
        /// Bottom.
        z_min: f64,
        /// Top.
        z_max: f64,
    },
}

impl Region {
    /// True when `p` lies inside.
    pub fn contains(&self, p: &Vec3) -> bool {
        match *self {
            Region::Box { min, max } => (0..3).all(|k| p[k] >= min[k] && p[k] <= max[k]),
            Region::Cylinder {
                center,
                radius,
                z_min,
                z_max,
            } => {
                let dx = p.x - center.x;
                let dy = p.y - center.y;
                dx * dx + dy * dy <= radius * radius && p.z >= z_min && p.z <= z_max
            }
        }
    }

    /// True when the sphere (`p`, `r`) lies entirely inside.
    pub fn contains_sphere(&self, p: &Vec3, r: f64) -> bool {
        match *self {
            Region::Box { min, max } => (0..3).all(|k| p[k] - r >= min[k] && p[k] + r <= max[k]),
            Region::Cylinder {
                center,
                radius,
                z_min,
                z_max,
            } => {
                let dx = p.x - center.x;
                let dy = p.y - center.y;
                radius >= r
                    && (dx * dx + dy * dy).sqrt() <= radius - r
                    && p.z - r >= z_min
                    && p.z + r <= z_max
            }
        }
    }

    /// Volume (m³).
    pub fn volume(&self) -> f64 {
        match *self {
            Region::Box { min, max } => (max - min).iter().product(),
            Region::Cylinder {
                radius,
                z_min,
                z_max,
                ..
            } => std::f64::consts::PI * radius * radius * (z_max - z_min),
        }
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Vec3 {
        match *self {
            Region::Box { min, max } => Vec3::new(
                rng.random_range(min.x..=max.x),
                rng.random_range(min.y..=max.y),
                rng.random_range(min.z..=max.z),
            ),
            Region::Cylinder {
                center,
                radius,
                z_min,
                z_max,
            } => {
                let r = radius * rng.random::<f64>().sqrt();
                let a = 2.0 * std::f64::consts::PI * rng.random::<f64>();
                Vec3::new(
                    center.x + r * a.cos(),
                    center.y + r * a.sin(),
                    rng.random_range(z_min..=z_max),
                )
            }
        }
    }
}

/// What to insert, where, and how fast.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InsertionSpec {
    /// The template of the inserted bodies.
    pub template: TemplateId,
    /// Where (every sphere of every body lies inside).
    pub region: Region,
    /// How many bodies in total.
    pub count: usize,
    /// Bodies per second; `None` inserts all at the first opportunity.
    pub rate: Option<f64>,
    /// Steps between insertion batches when `rate` is set (LIGGGHTS `insert_every`).
    pub insert_every: u64,
    /// Initial velocity of every body.
    pub velocity: Vec3,
    /// RNG seed.
    pub seed: u64,
    /// Attempts per body before giving up on it in this batch.
    pub max_attempts: usize,
}

impl InsertionSpec {
    /// All `count` bodies at once, at rest, 1000 attempts each.
    pub fn all_at_once(
        template: TemplateId,
        region: Region,
        count: usize,
        seed: u64,
    ) -> InsertionSpec {
        InsertionSpec {
            template,
            region,
            count,
            rate: None,
            insert_every: 1,
            velocity: Vec3::zeros(),
            seed,
            max_attempts: 1000,
        }
    }
}

/// Progress of a scheduled insertion (part of the saved state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct InsertionState {
    pub spec: InsertionSpec,
    pub start_step: u64,
    pub inserted: usize,
    pub batches: u64,
    pub failed_attempts: u64,
    pub not_placed: usize,
    rng_seed: [u8; 32],
    rng_word_hi: u64,
    rng_word_lo: u64,
}

impl InsertionState {
    pub fn new(spec: InsertionSpec, step: u64) -> InsertionState {
        let rng = ChaCha8Rng::seed_from_u64(spec.seed);
        InsertionState {
            spec,
            start_step: step,
            inserted: 0,
            batches: 0,
            failed_attempts: 0,
            not_placed: 0,
            rng_seed: rng.get_seed(),
            rng_word_hi: 0,
            rng_word_lo: 0,
        }
    }

    fn rng(&self) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::from_seed(self.rng_seed);
        r.set_word_pos(((self.rng_word_hi as u128) << 64) | self.rng_word_lo as u128);
        r
    }

    fn store_rng(&mut self, r: &ChaCha8Rng) {
        let w = r.get_word_pos();
        self.rng_word_hi = (w >> 64) as u64;
        self.rng_word_lo = w as u64;
    }

    pub fn done(&self) -> bool {
        self.inserted >= self.spec.count
    }
}

/// A uniformly random rotation (Shoemake).
fn random_quat(rng: &mut ChaCha8Rng) -> Quat {
    let u1: f64 = rng.random();
    let u2: f64 = rng.random();
    let u3: f64 = rng.random();
    let tau = 2.0 * std::f64::consts::PI;
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let mut q = [
        b * (tau * u3).cos(),
        a * (tau * u2).sin(),
        a * (tau * u2).cos(),
        b * (tau * u3).sin(),
    ];
    qnormalize(&mut q);
    q
}

/// Where one inserted body goes: its centre of mass and its orientation
/// (body principal frame → world), moving at the insertion's velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Placement {
    pub com: Vec3,
    pub q: Quat,
}

/// Places up to `n` bodies of `st` (template `tp`) clear of the existing
/// spheres (`xs`, `rs`) and of each other; returns where, in placement
/// order. The caller adds them to the world.
pub(crate) fn place_batch(
    xs_existing: &[Vec3],
    rs_existing: &[f64],
    tp: &PreparedTemplate,
    st: &mut InsertionState,
    n: usize,
) -> Vec<Placement> {
    let mut rng = st.rng();
    let cell = 2.0
        * rs_existing
            .iter()
            .copied()
            .chain(tp.radii.iter().copied())
            .fold(0.0, f64::max);
    let key = |p: &Vec3| {
        (
            (p.x / cell).floor() as i64,
            (p.y / cell).floor() as i64,
            (p.z / cell).floor() as i64,
        )
    };
    // Hash grid of the existing spheres (insertion is rare; a HashMap is fine here).
    let mut grid: HashMap<(i64, i64, i64), Vec<(Vec3, f64)>> = HashMap::new();
    for (x, r) in xs_existing.iter().zip(rs_existing) {
        grid.entry(key(x)).or_default().push((*x, *r));
    }
    let mut placed = Vec::new();
    let mut xs: Vec<Vec3> = Vec::with_capacity(tp.local.len());
    'body: for _ in 0..n {
        for _ in 0..st.spec.max_attempts.max(1) {
            let q = random_quat(&mut rng);
            let com = st.spec.region.sample(&mut rng);
            let mut qb = qmul(&q, &tp.body_to_template);
            qnormalize(&mut qb);
            let rot = quat_to_mat(&qb);
            xs.clear();
            let mut ok = true;
            for (local, &r) in tp.local.iter().zip(&tp.radii) {
                let x = com + rot * local;
                if !st.spec.region.contains_sphere(&x, r) {
                    ok = false;
                    break;
                }
                let (kx, ky, kz) = key(&x);
                'cells: for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            if let Some(v) = grid.get(&(kx + dx, ky + dy, kz + dz)) {
                                for (y, ry) in v {
                                    if (x - y).norm_squared() < (r + ry) * (r + ry) {
                                        ok = false;
                                        break 'cells;
                                    }
                                }
                            }
                        }
                    }
                }
                if !ok {
                    break;
                }
                xs.push(x);
            }
            if ok {
                for (x, &r) in xs.iter().zip(&tp.radii) {
                    grid.entry(key(x)).or_default().push((*x, r));
                }
                placed.push(Placement { com, q: qb });
                continue 'body;
            }
            st.failed_attempts += 1;
        }
    }
    st.inserted += placed.len();
    st.store_rng(&rng);
    placed
}

/// How many bodies scheduled insertion `st` owes at step `step` (0 when
/// it is not due), counting the batch: rate × (batches + 1) × every × Δt
/// cumulatively, or everything left for an all-at-once insertion.
pub(crate) fn due_now(st: &mut InsertionState, step: u64, dt: f64) -> usize {
    if st.done() {
        return 0;
    }
    let since = step - st.start_step;
    let every = st.spec.insert_every.max(1);
    let due = match st.spec.rate {
        None => st.spec.count - st.inserted,
        Some(rate) => {
            if !since.is_multiple_of(every) {
                return 0;
            }
            let target = ((rate * (st.batches + 1) as f64 * every as f64 * dt).round() as usize)
                .min(st.spec.count);
            target.saturating_sub(st.inserted)
        }
    };
    st.batches += 1;
    due
}

/// Records the outcome of a batch of an all-at-once insertion: one try;
/// what did not fit is dropped, not retried every step.
pub(crate) fn finish_batch(st: &mut InsertionState, due: usize, placed: usize) {
    if st.spec.rate.is_none() {
        st.not_placed += due - placed;
        st.spec.count = st.inserted;
    }
}
