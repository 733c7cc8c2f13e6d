//! Inserting clumps: footprints and columns, the sleeve of an overfull
//! column, deterministic sub-seeds.

use demflow_dem::{Region, Vec3};
use demflow_engine_api::EngineError;

use super::errors::dem_err;
use super::scene::Scene;

/// A loose fill column taller than its rectangular container gets a
/// temporary sleeve (`width_x` × `width_y`, from `container_top` to the
/// column's top plus one clump) so nothing spills before it settles; the
/// caller removes it after the fill phase. `None` when the column fits.
pub fn add_sleeve_if_overfull(
    rig: &str,
    scene: &mut Scene,
    width_x: f64,
    width_y: f64,
    container_top: f64,
    column_top: f64,
) -> Result<Option<demflow_dem::WallId>, EngineError> {
    if column_top <= container_top {
        return Ok(None);
    }
    let sleeve = demflow_dem::mesh::rect_tube(
        demflow_dem::Vec3::new(0.0, 0.0, container_top),
        width_x,
        width_y,
        column_top + scene.clump_length - container_top,
    );
    let id = scene
        .world
        .add_wall(demflow_dem::Wall::mesh("sleeve", sleeve, scene.wall))
        .map_err(dem_err(rig))?;
    Ok(Some(id))
}

/// A random-looking but deterministic sub-seed for one use of the run seed.
pub fn sub_seed(seed: u64, salt: u64) -> u64 {
    // SplitMix64 finaliser: distinct salts give unrelated streams.
    let mut z = seed.wrapping_add(salt.wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The horizontal footprint of a column of clumps to insert.
#[derive(Debug, Clone, Copy)]
pub enum Footprint {
    /// A circle of `radius` about (x, y).
    Circle {
        /// Centre (x, y) [m].
        center: [f64; 2],
        /// Radius [m].
        radius: f64,
    },
    /// An axis-aligned rectangle.
    Rect {
        /// Lower corner (x, y) [m].
        min: [f64; 2],
        /// Upper corner (x, y) [m].
        max: [f64; 2],
    },
}

/// Inserts `count` clumps at once, at rest, in a column on `footprint`
/// from `z0` up, as loosely as random placement allows (a fifth of the
/// column's volume, far below where random placement of clumps jams), and
/// returns the column's top. The caller walls the column in (a sleeve above
/// the container) so that the loose column settles into the container, the
/// numerical twin of filling "from 5 mm above until overflowing".
pub fn insert_column(
    rig: &str,
    scene: &mut Scene,
    footprint: Footprint,
    z0: f64,
    count: usize,
    seed: u64,
) -> Result<f64, EngineError> {
    let vc = scene.clump_volume;
    let l = scene.clump_length;
    let (area, region_of): (f64, Box<dyn Fn(f64) -> Region>) = match footprint {
        Footprint::Circle { center, radius } => {
            let r = radius - 0.3 * l;
            (
                std::f64::consts::PI * r * r,
                Box::new(move |top| Region::Cylinder {
                    center: Vec3::new(center[0], center[1], 0.0),
                    radius: r,
                    z_min: z0,
                    z_max: top,
                }),
            )
        }
        Footprint::Rect { min, max } => {
            let (a, b) = (
                [min[0] + 0.3 * l, min[1] + 0.3 * l],
                [max[0] - 0.3 * l, max[1] - 0.3 * l],
            );
            (
                (b[0] - a[0]) * (b[1] - a[1]),
                Box::new(move |top| Region::Box {
                    min: Vec3::new(a[0], a[1], z0),
                    max: Vec3::new(b[0], b[1], top),
                }),
            )
        }
    };
    if !(area > 0.0) {
        return Err(EngineError::Failed {
            rig: rig.into(),
            message: "the fill column is narrower than a clump".into(),
        });
    }
    let top = z0 + count as f64 * vc / (0.2 * area) + l;
    let mut spec =
        demflow_dem::InsertionSpec::all_at_once(scene.template, region_of(top), count, seed);
    spec.max_attempts = 20_000;
    scene.world.insert_now(spec).map_err(dem_err(rig))?;
    Ok(top)
}
