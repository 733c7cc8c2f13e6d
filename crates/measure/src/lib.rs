//! Objective measurement of bulk responses from particle data.
//!
//! One measurement implementation for every engine: the embedded engine and
//! LIGGGHTS dumps both reduce to plain data (sphere positions and radii,
//! clump centres of mass and masses, time series), and this crate knows
//! nothing about where they came from. Every function is a pure function of
//! its inputs; SI units throughout (m, kg, s, N, Pa; angles in degrees).
//!
//! | rig | response | function |
//! | --- | --- | --- |
//! | bulk density cup | bulk density | [`bulk_density`] |
//! | Jenike wall shear | wall friction angle | [`wall_friction`], [`steady_stress`] |
//! | full / split pipe | angle of repose | [`repose_angle`] |
//! | double cell | drained and poured angles | [`double_cell_angles`], [`planar_flank_angle`] |
//! | inclined plane | sliding angle | [`sliding_onset`] |
//! | silo | mass flow rate, snapshot times | [`mass_flow_rate`], [`snapshot_times`] |
//! | chute | remaining mass | [`mass_in_region`] |
//! | reports | side-view projection | [`side_view`] |
//!
//! Angles of repose are measured from the free surface found as described in
//! [`surface`]: connected-body stray rejection, a highest-sphere-top height
//! map on equal-area cells, isolated-bin and median-profile outlier
//! rejection, and a straight-line fit to the flank between set fractions of
//! the heap height. Results carry their own quality (R², point counts,
//! spread between sectors or sides) and [`Warning`]s when the rig looks too
//! small, so that a mis-sized rig shows itself instead of producing a
//! plausible number.

#![warn(missing_docs)]

pub mod error;
pub mod heap;
pub mod planar;
pub mod region;
pub mod shear;
pub mod silo;
pub mod sliding;
pub mod slip;
pub mod surface;
pub mod view;
pub mod warning;

pub use error::MeasureError;
pub use heap::{HeapAngle, HeapCentre, HeapConfig, Pedestal, SectorAngle, SectorFit, repose_angle};
pub use planar::{
    Descends, DoubleCellAngles, DoubleCellLayout, PlanarAngle, PlanarConfig, PlanarFlank,
    PlanarRegion, double_cell_angles, planar_flank_angle,
};
pub use region::{BulkDensity, Cylinder, OrientedBox, RegionMass, bulk_density, mass_in_region};
pub use shear::{
    LoadStress, ShearSample, ShearWindow, WallFriction, ring_area, steady_stress, wall_friction,
    wall_friction_from_stresses,
};
pub use silo::{
    DEFAULT_FLOW_WINDOW, DEFAULT_SNAPSHOT_FRACTIONS, MassFlowRate, SnapshotTime, mass_flow_rate,
    snapshot_times,
};
pub use sliding::{SlidingConfig, SlidingOnset, TiltSample, sliding_onset};
pub use slip::{BodySample, FailureMode, LinerContact, SlipAccumulator, SlipDiagnostic};
pub use surface::SurfaceConfig;
pub use view::{ViewAxis, side_view};
pub use warning::Warning;
