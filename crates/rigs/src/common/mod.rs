//! What every rig shares: the DEM parameter set, the scene (materials,
//! pair table, scaled clump template, timestep), run phases with a
//! kinetic-energy stop criterion and progress reports, the time series,
//! inserting clumps, and the output files. One file per part; this file
//! only re-exports them, so `common::X` paths name every part.

mod errors;
mod fill;
mod output;
mod params;
mod runner;
mod scene;
mod series;

pub use errors::{dem_err, io_err};
pub use fill::{Footprint, add_sleeve_if_overfull, insert_column, sub_seed};
pub use output::{base_details, write_csv, write_final};
pub use params::{Params, all_parameters};
pub use runner::{Runner, Settle};
pub use scene::{Scene, rayleigh_time};
pub(crate) use series::SeriesState;
pub use series::TimeSeries;
