//! The time series every run records ([`TimeSeries`]), saved in checkpoints.

use std::io::Write;
use std::path::Path;

use demflow_dem::{Vec3, World};
use demflow_engine_api::EngineError;

use serde::{Deserialize, Serialize};

use super::errors::io_err;

/// A rig-specific column of a [`TimeSeries`]: a scalar of the world.
pub(crate) type Tracked<'a> = (String, Box<dyn Fn(&World) -> f64 + 'a>);

/// One sample of a [`TimeSeries`].
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct Sample {
    #[serde(with = "crate::resume::bits")]
    time: f64,
    phase: String,
    clumps: usize,
    #[serde(with = "crate::resume::bits")]
    mass: f64,
    #[serde(with = "crate::resume::bits")]
    kinetic_energy: f64,
    #[serde(with = "crate::resume::bits_vec")]
    tracked: Vec<f64>,
    /// (index into `TimeSeries::walls`, force on that wall).
    walls: Vec<(usize, Vec3)>,
}

/// The per-interval scalars of one rig run, the simulation node's time
/// series (one CSV): time since the run's first phase began, phase, clump
/// count, total clump mass, kinetic energy, the rig's tracked quantities
/// ([`TimeSeries::track`]: mass in the container, lid height, …) and the
/// force the particles exert on every wall, summed by wall name (x, y, z;
/// empty while no wall of that name exists, e.g. a removed gate).
///
/// Samples are taken at the phases' callback steps ([`Runner::phase`]'s
/// `every`, ~0.01 s by default) once `interval` has passed since the last
/// one, and at the start and end of every phase, so the end state of each
/// phase is always in the record. Wall forces are those of the last step
/// (instantaneous, as LIGGGHTS prints them), not averages.
pub struct TimeSeries<'a> {
    /// Simulated time between samples [s].
    pub interval: f64,
    origin: Option<f64>,
    tracked: Vec<Tracked<'a>>,
    walls: Vec<String>,
    samples: Vec<Sample>,
}

/// What a [`TimeSeries`] has recorded (its tracked columns are code, not
/// state): saved in a checkpoint.
#[derive(Clone, Serialize, Deserialize)]
pub(crate) struct SeriesState {
    origin: Option<f64>,
    walls: Vec<String>,
    samples: Vec<Sample>,
}

impl<'a> TimeSeries<'a> {
    /// The recorded samples, for a checkpoint.
    pub(crate) fn state(&self) -> SeriesState {
        SeriesState {
            origin: self.origin,
            walls: self.walls.clone(),
            samples: self.samples.clone(),
        }
    }

    /// Replaces the recorded samples by a checkpoint's.
    pub(crate) fn restore(&mut self, s: SeriesState) {
        self.origin = s.origin;
        self.walls = s.walls;
        self.samples = s.samples;
    }

    /// An empty series sampled every `interval` s.
    pub fn new(interval: f64) -> TimeSeries<'a> {
        TimeSeries {
            interval,
            origin: None,
            tracked: Vec::new(),
            walls: Vec::new(),
            samples: Vec::new(),
        }
    }

    /// Adds a rig-specific column `name` (with its unit, e.g.
    /// `cup_mass_kg`) computed from the world at every sample. Columns
    /// tracked after the first sample read NaN (empty) before.
    pub fn track(&mut self, name: &str, f: impl Fn(&World) -> f64 + 'a) {
        self.tracked.push((name.to_string(), Box::new(f)));
    }

    /// Records a sample when `interval` has passed since the last one (or
    /// always with `force`, unless the last sample is of this very time).
    pub fn sample(&mut self, world: &World, phase: &'static str, force: bool) {
        let t = world.time();
        let dt = world.config().dt;
        let origin = *self.origin.get_or_insert(t);
        if let Some(last) = self.samples.last() {
            let since = t - origin - last.time;
            // Callbacks every round(interval/dt) steps come at most half a
            // step early; 0.6 dt keeps every one of them.
            let due = since >= self.interval - 0.6 * dt;
            if since < 0.5 * dt || !(force || due) {
                return;
            }
        }
        let mut walls: Vec<(usize, Vec3)> = Vec::new();
        for id in world.live_walls() {
            let (Some(name), Some(load)) = (world.wall_name(id), world.wall_load(id)) else {
                continue;
            };
            let k = match self.walls.iter().position(|w| w == name) {
                Some(k) => k,
                None => {
                    self.walls.push(name.to_string());
                    self.walls.len() - 1
                }
            };
            match walls.iter_mut().find(|(j, _)| *j == k) {
                Some((_, f)) => *f += load.force,
                None => walls.push((k, load.force)),
            }
        }
        self.samples.push(Sample {
            time: t - origin,
            phase: phase.to_string(),
            clumps: world.body_count(),
            mass: world.bodies().map(|b| b.mass).sum(),
            kinetic_energy: world.kinetic_energy(),
            tracked: self.tracked.iter().map(|(_, f)| f(world)).collect(),
            walls,
        });
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// (time since the first phase began [s], value) of a tracked column,
    /// over the samples of `phase` (all phases when `None`).
    pub fn column(&self, name: &str, phase: Option<&str>) -> Option<Vec<(f64, f64)>> {
        let k = self.tracked.iter().position(|(n, _)| n == name)?;
        Some(
            self.samples
                .iter()
                .filter(|s| phase.is_none_or(|p| p == s.phase))
                .map(|s| (s.time, s.tracked.get(k).copied().unwrap_or(f64::NAN)))
                .collect(),
        )
    }

    /// The CSV header: fixed columns, tracked columns, wall force columns.
    pub fn header(&self) -> Vec<String> {
        let mut h: Vec<String> = ["time_s", "phase", "clumps", "mass_kg", "kinetic_energy_J"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        h.extend(self.tracked.iter().map(|(n, _)| n.clone()));
        for w in &self.walls {
            for c in ["x", "y", "z"] {
                h.push(format!("wall_{w}_f{c}_N"));
            }
        }
        h
    }

    /// Writes the series as CSV to `path` (numbers in full precision,
    /// missing values as empty cells).
    pub fn write(&self, path: &Path) -> Result<(), EngineError> {
        let cell = |x: f64| {
            if x.is_finite() {
                // + 0.0 turns the −0 of an empty sum into 0.
                format!("{:e}", x + 0.0)
            } else {
                String::new()
            }
        };
        let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io_err(path))?);
        writeln!(f, "{}", self.header().join(",")).map_err(io_err(path))?;
        for s in &self.samples {
            let mut line = vec![
                cell(s.time),
                s.phase.clone(),
                s.clumps.to_string(),
                cell(s.mass),
                cell(s.kinetic_energy),
            ];
            for k in 0..self.tracked.len() {
                line.push(cell(s.tracked.get(k).copied().unwrap_or(f64::NAN)));
            }
            for k in 0..self.walls.len() {
                match s.walls.iter().find(|(j, _)| *j == k) {
                    Some((_, f)) => line.extend([cell(f.x), cell(f.y), cell(f.z)]),
                    None => line.extend([String::new(), String::new(), String::new()]),
                }
            }
            writeln!(f, "{}", line.join(",")).map_err(io_err(path))?;
        }
        f.flush().map_err(io_err(path))
    }
}
