//! Errors of the DEM engine.

use std::path::PathBuf;

/// Everything that can go wrong building or running a DEM world.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    /// A material property is out of range.
    #[error("material '{name}': {field} = {value} is invalid, expected {expected}")]
    InvalidMaterial {
        /// Material name.
        name: String,
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// An interaction property is out of range.
    #[error("interaction {pair}: {field} = {value} is invalid, expected {expected}")]
    InvalidInteraction {
        /// "a–b" material names.
        pair: String,
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is accepted.
        expected: &'static str,
    },
    /// A material id that the world does not know.
    #[error("unknown material id {0}")]
    UnknownMaterial(u32),
    /// Two materials that meet have no interaction properties.
    #[error("no interaction set between materials '{a}' and '{b}' (call set_interaction)")]
    MissingInteraction {
        /// First material.
        a: String,
        /// Second material.
        b: String,
    },
    /// A clump template is malformed.
    #[error("clump template: {0}")]
    InvalidTemplate(String),
    /// An unknown template id.
    #[error("unknown clump template id {0}")]
    UnknownTemplate(u32),
    /// An unknown or removed wall.
    #[error("unknown or removed wall id {0}")]
    UnknownWall(u32),
    /// A mesh is malformed.
    #[error("mesh: {0}")]
    InvalidMesh(String),
    /// A configuration value is out of range.
    #[error("configuration: {field} = {value} is invalid, expected {expected}")]
    InvalidConfig {
        /// Offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is accepted.
        expected: String,
    },
    /// The timestep exceeds 0.2 × the Rayleigh time (contact-model.md, "Timestep check").
    #[error(
        "timestep {dt:e} s is above 0.2 × Rayleigh time ({limit:e} s): Rayleigh time {rayleigh:e} s, Hertz time {hertz} s; reduce the timestep below {limit:e} s"
    )]
    TimestepTooLarge {
        /// The requested timestep.
        dt: f64,
        /// The Rayleigh time t_R.
        rayleigh: f64,
        /// 0.2 × t_R.
        limit: f64,
        /// The Hertz time, formatted (may be "inf" when nothing moves).
        hertz: String,
    },
    /// An insertion could not place all of its particles.
    #[error(
        "insertion: placed only {placed} of {wanted} particles in the region after {attempts} attempts (region too small or too full)"
    )]
    InsertionFailed {
        /// How many were placed.
        placed: usize,
        /// How many were asked for.
        wanted: usize,
        /// Attempts made.
        attempts: usize,
    },
    /// The servo wall's maximum speed would move it by more than half the skin per step.
    #[error("servo wall {wall}: v_max = {v_max} m/s must be below skin/(2Δt) = {limit} m/s")]
    ServoTooFast {
        /// Wall id.
        wall: u32,
        /// Requested maximum speed.
        v_max: f64,
        /// The limit.
        limit: f64,
    },
    /// The state became non-finite (a blow-up: timestep too large or overlapping insertion).
    #[error(
        "simulation blew up at step {step} (t = {time} s): body {body} has a non-finite position or velocity"
    )]
    NonFinite {
        /// Step number.
        step: u64,
        /// Simulated time.
        time: f64,
        /// Body id.
        body: u64,
    },
    /// A thread pool could not be created.
    #[error("thread pool with {threads} threads: {message}")]
    ThreadPool {
        /// Requested threads.
        threads: usize,
        /// The reason.
        message: String,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A file has the wrong content.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, where.
        message: String,
    },
    /// A saved state cannot be loaded.
    #[error("state: {0}")]
    State(String),
    /// The LIGGGHTS reference run failed.
    #[error("LIGGGHTS: {0}")]
    Liggghts(String),
}

impl DemError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> DemError {
        DemError::Io {
            path: path.into(),
            source,
        }
    }
}
