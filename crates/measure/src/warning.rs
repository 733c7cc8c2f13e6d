//! Warnings a measurement attaches to its result: the value is still
//! returned, but the rig that produced it may be too small or mis-sized.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A reason to distrust (not reject) a measured angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Warning {
    /// The heap is lower than the recommended number of particle sizes
    /// (`docs/rigs.md`, "Full pipe angle of repose": a heap at least ~10
    /// particle sizes tall).
    HeapTooLow {
        /// Heap height \[m\].
        height: f64,
        /// Particle size used for the comparison \[m\].
        particle_size: f64,
        /// Recommended minimum in particle sizes.
        min_particles: f64,
    },
    /// Heap spheres reach the pedestal edge: material may have fallen off
    /// and the toe is cut.
    ReachesPedestalEdge {
        /// Spheres within half a diameter of the edge.
        n_spheres: usize,
        /// Pedestal radius \[m\].
        pedestal_radius: f64,
    },
    /// A flank's far end touches the end of its region (a cell wall): the
    /// slope may be cut short.
    ReachesBoundary {
        /// Which flank.
        flank: String,
        /// The boundary coordinate \[m\].
        at: f64,
    },
    /// The angle varies between sectors more than the limit.
    LargeSectorSpread {
        /// Standard deviation over the sectors \[deg\].
        std_deg: f64,
        /// Smallest sector angle \[deg\].
        min_deg: f64,
        /// Largest sector angle \[deg\].
        max_deg: f64,
        /// The configured limit on the standard deviation \[deg\].
        limit_deg: f64,
    },
    /// One sector or flank gave no angle.
    FlankFailed {
        /// Which sector or flank.
        flank: String,
        /// Why.
        reason: String,
    },
    /// Many spheres were rejected as strays.
    ManyStrays {
        /// Spheres rejected.
        n_rejected: usize,
        /// Spheres considered.
        n_total: usize,
    },
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::HeapTooLow {
                height,
                particle_size,
                min_particles,
            } => write!(
                f,
                "the heap is only {:.1} particle sizes tall ({:.1} mm for {:.2} mm particles; keep it at \
                 least {min_particles} tall): the angle is dominated by particle-scale roughness, enlarge \
                 the rig (or calibrate a finer particle model: the campaign's `particle.scale`)",
                height / particle_size,
                height * 1e3,
                particle_size * 1e3
            ),
            Warning::ReachesPedestalEdge {
                n_spheres,
                pedestal_radius,
            } => write!(
                f,
                "{n_spheres} heap spheres reach the edge of the {:.1} mm pedestal: material has run off and \
                 the toe is cut; use a larger pedestal or less material",
                2e3 * pedestal_radius
            ),
            Warning::ReachesBoundary { flank, at } => write!(
                f,
                "the {flank} flank reaches the end of its region at x = {:.1} mm (a wall?): its slope may \
                 be cut short",
                at * 1e3
            ),
            Warning::LargeSectorSpread {
                std_deg,
                min_deg,
                max_deg,
                limit_deg,
            } => write!(
                f,
                "the angle varies between sectors from {min_deg:.1}° to {max_deg:.1}° (std {std_deg:.1}°, \
                 limit {limit_deg:.1}°): the heap is irregular or too small to give one angle"
            ),
            Warning::FlankFailed { flank, reason } => write!(f, "no angle for {flank}: {reason}"),
            Warning::ManyStrays {
                n_rejected,
                n_total,
            } => write!(
                f,
                "{n_rejected} of {n_total} spheres were not connected to the heap and were ignored"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_state_the_numbers_and_the_remedy() {
        let w = Warning::HeapTooLow {
            height: 0.019,
            particle_size: 0.004,
            min_particles: 10.0,
        };
        let m = w.to_string();
        assert!(
            m.contains("4.8 particle sizes") && m.contains("19.0 mm") && m.contains("enlarge"),
            "{m}"
        );
        let m = Warning::ReachesPedestalEdge {
            n_spheres: 12,
            pedestal_radius: 0.115,
        }
        .to_string();
        assert!(
            m.contains("12 heap spheres") && m.contains("230.0 mm"),
            "{m}"
        );
        let w = Warning::LargeSectorSpread {
            std_deg: 4.0,
            min_deg: 5.0,
            max_deg: 17.0,
            limit_deg: 2.5,
        };
        assert!(w.to_string().contains("from 5.0° to 17.0°"));
        let json = serde_json::to_string(&w).unwrap();
        assert!(json.contains(r#""kind":"large_sector_spread""#), "{json}");
        assert_eq!(serde_json::from_str::<Warning>(&json).unwrap(), w);
    }
}
