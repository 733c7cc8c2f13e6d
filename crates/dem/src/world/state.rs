//! What a world is made of: [`Core`], everything that defines the state
//! (serialised by `save_state`, so a restored world continues bitwise), and
//! [`Workspace`], the reusable buffers the stages derive from it (never
//! saved: `World::from_core` rebuilds them).

use serde::{Deserialize, Serialize};

use crate::clump::PreparedTemplate;
use crate::insert::InsertionState;
use crate::material::MaterialTable;
use crate::math::{Mat3, Quat, Vec3};
use crate::wall::WallState;

use super::config::SimConfig;

pub(crate) const MAX_WALL_CONTACTS: usize = 4;
pub(crate) const NO_TRI: u32 = u32::MAX;

/// One sphere's contact with one wall feature, with its tangential history.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct WallSlot {
    pub wall: u32,
    pub tri: u32,
    pub normal: Vec3,
    pub hist: Vec3,
    /// Force on the sphere and its torque about the sphere centre (last step).
    pub force: Vec3,
    pub torque: Vec3,
}

/// The wall contacts of one sphere (at most [`MAX_WALL_CONTACTS`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct WallSlots {
    pub n: u8,
    pub slot: [WallSlot; MAX_WALL_CONTACTS],
}

/// Everything that defines the state (serialised by save_state).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Core {
    pub config: SimConfig,
    pub time: f64,
    pub step: u64,
    pub next_body_id: u64,
    pub materials: MaterialTable,
    pub templates: Vec<PreparedTemplate>,
    // Bodies (structure of arrays).
    pub b_id: Vec<u64>,
    pub b_template: Vec<u32>,
    pub b_x: Vec<Vec3>,
    pub b_v: Vec<Vec3>,
    pub b_q: Vec<Quat>,
    pub b_l: Vec<Vec3>,
    pub b_w: Vec<Vec3>,
    pub b_f: Vec<Vec3>,
    pub b_t: Vec<Vec3>,
    pub b_mass: Vec<f64>,
    pub b_moments: Vec<Vec3>,
    pub b_sph: Vec<u32>,
    // Spheres (structure of arrays); the spheres of a body are contiguous.
    pub s_body: Vec<u32>,
    pub s_local: Vec<Vec3>,
    pub s_r: Vec<f64>,
    pub s_mat: Vec<u32>,
    pub s_mass: Vec<f64>,
    pub s_x: Vec<Vec3>,
    pub s_v: Vec<Vec3>,
    pub s_w: Vec<Vec3>,
    pub walls: Vec<WallState>,
    // Neighbour state: reference positions, sorted pair list with history.
    pub nb_valid: bool,
    pub x_ref: Vec<Vec3>,
    pub wall_ref: Vec<(Mat3, Vec3)>,
    pub pair_i: Vec<u32>,
    pub pair_j: Vec<u32>,
    pub pair_hist: Vec<Vec3>,
    pub cand_start: Vec<u32>,
    pub cand: Vec<(u32, u32)>,
    pub wall_slots: Vec<WallSlots>,
    /// Copy of each sphere's `wall_slots[s].n`, packed so that the many
    /// spheres without wall contacts are checked without touching their slots.
    /// Derived: not saved, rebuilt on load.
    #[serde(skip)]
    pub wall_n: Vec<u8>,
    pub insertions: Vec<InsertionState>,
    pub forces_valid: bool,
    pub timestep_checked: bool,
}

/// What a touching pair leaves for its sphere j: the force on i (j gets
/// −f) and the torque on j.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct JOut {
    pub f: Vec3,
    pub tj: Vec3,
}

/// Reusable buffers (not part of the state).
#[derive(Default)]
pub(crate) struct Workspace {
    /// The j-side outputs of the touching pairs, packed per chunk of spheres;
    /// the last entry is always zero (see `pair_slot`).
    pub j_out: Vec<JOut>,
    /// Where in `j_out` each listed pair's output lies; pairs that do not
    /// touch point at the zero entry at the end, so the gather adds without
    /// a (badly predicted) branch.
    pub pair_slot: Vec<u32>,
    /// Sum of the pair forces and torques on each sphere from the pairs where
    /// it is sphere i, in pair order (written by the pair pass).
    pub s_pair_ft: Vec<(Vec3, Vec3)>,
    /// The pairs of sphere s as sphere i: `pair_start[s]..pair_start[s + 1]`
    /// (the pair list is sorted by i).
    pub pair_start: Vec<u32>,
    /// The pairs where sphere s is sphere j, in pair order:
    /// `j_pairs[j_start[s]..j_start[s + 1]]`.
    pub j_start: Vec<u32>,
    pub j_pairs: Vec<u32>,
    /// (r_i + r_j)² of each listed pair: the overlap test streams this
    /// instead of looking up both radii.
    pub pair_cut2: Vec<f64>,
    /// Whether each sphere was within its radius plus the skin of a fixed
    /// plane when the lists were last built (see `build_gather`).
    pub s_near_plane: Vec<bool>,
    /// The live planes that move (checked for every sphere).
    pub moving_planes: Vec<(u32, Vec3, Vec3)>,
    pub cell_start: Vec<u32>,
    pub cell_items: Vec<u32>,
    /// Position and radius of the spheres in `cell_items` order.
    pub cell_pos: Vec<[f64; 4]>,
    /// Body of the spheres in `cell_items` order.
    pub cell_body: Vec<u32>,
    /// Fill cursor per cell (scratch for the counting sort).
    pub cell_fill: Vec<u32>,
    pub s_cell: Vec<u32>,
    pub inv_mom_valid: bool,
    pub planes: Vec<(u32, Vec3, Vec3)>,
    /// Per body-pass chunk, in sphere order: (wall, force on the sphere,
    /// its torque about the origin) of each wall contact, for `wall_loads`.
    pub wall_contrib: Vec<Vec<(u32, Vec3, Vec3)>>,
    /// Inverse principal moments of each body.
    pub b_inv_mom: Vec<Vec3>,
    /// Body index of each body id (u32::MAX when removed).
    pub id_index: Vec<u32>,
}

/// Bodies per parallel chunk in the body passes.
pub(crate) const BCH: usize = 64;

/// A raw pointer that parallel chunks use to write disjoint elements.
#[derive(Clone, Copy)]
pub(crate) struct SyncPtr<T>(*mut T, usize);
// SAFETY: used only where every index is written by exactly one chunk.
unsafe impl<T> Send for SyncPtr<T> {}
unsafe impl<T> Sync for SyncPtr<T> {}
impl<T> SyncPtr<T> {
    pub fn new(v: &mut [T]) -> SyncPtr<T> {
        SyncPtr(v.as_mut_ptr(), v.len())
    }
    /// # Safety
    /// No other reference to element `i` may exist while the result lives.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn at(&self, i: usize) -> &mut T {
        assert!(i < self.1);
        unsafe { &mut *self.0.add(i) }
    }
    /// Elements `start..end` as one slice.
    /// # Safety
    /// No other reference to these elements may exist while the result lives.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn slice(&self, start: usize, end: usize) -> &mut [T] {
        assert!(start <= end && end <= self.1);
        unsafe { std::slice::from_raw_parts_mut(self.0.add(start), end - start) }
    }
}
