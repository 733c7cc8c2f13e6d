//! The contact laws, exactly as contact-model.md writes LIGGGHTS 3.8's
//! `hertz / tangential history / rolling_friction cdt / cohesion sjkr`.
//!
//! One function computes one contact (sphere–sphere or sphere–wall) from the
//! geometry, the kinematics, the pair coefficients and the tangential spring
//! history; evaluation order is LIGGGHTS's: surface → normal → cohesion →
//! tangential → rolling (contact-model.md, "Cohesion / adhesion, SJKR").

use crate::material::PairCoeffs;
use crate::math::Vec3;

/// Geometry and kinematics of one contact, as seen from sphere i.
#[derive(Clone, Copy, Debug)]
pub struct ContactInput {
    /// Unit normal pointing from the partner (sphere j or wall) to sphere i.
    pub n: Vec3,
    /// Overlap δ > 0.
    pub delta: f64,
    /// Pair: distance of the centres r. Wall: unused.
    pub r: f64,
    /// Radius of sphere i.
    pub ri: f64,
    /// Radius of sphere j; 0 for a wall.
    pub rj: f64,
    /// Effective radius R* (R_i for a wall).
    pub reff: f64,
    /// Effective mass m* (m_i for a wall; each clump sphere carries the whole clump mass).
    pub meff: f64,
    /// Velocity of i minus velocity of j (for a wall: the wall's velocity at the contact point).
    pub vrel: Vec3,
    /// Angular velocity of i.
    pub wi: Vec3,
    /// Angular velocity of j (zero for a wall).
    pub wj: Vec3,
    /// True for a wall contact (cohesion area and rolling lever differ).
    pub wall: bool,
}

/// Result of one contact, acting on sphere i (j receives −force and `torque_j`).
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactOutput {
    /// Total force on i.
    pub force: Vec3,
    /// Torque on i about its centre.
    pub torque_i: Vec3,
    /// Torque on j about its centre (unused for walls).
    pub torque_j: Vec3,
    /// The normal force F_n (Hertz spring + damping, before cohesion).
    pub normal_force: f64,
}

/// Computes one contact and updates the tangential spring history `s`.
///
/// Follows contact-model.md line by line: Hertz normal force with restitution
/// damping, not clamped at zero (no `limitForce`); SJKR cohesion along n, not
/// part of the Coulomb limit; tangential spring with history projected on the
/// tangent plane (length not restored), Coulomb slip without damping; CDT
/// rolling torque from the elastic normal force.
#[inline(always)]
pub fn contact_force(c: &ContactInput, k: &PairCoeffs, s: &mut Vec3, dt: f64) -> ContactOutput {
    let n = c.n;
    let delta = c.delta;
    // Normal model (Hertz).
    let vn = c.vrel.dot(&n);
    let vt = c.vrel - n * vn;
    let sqrtval = (c.reff * delta).sqrt();
    let sn = 2.0 * k.e_star * sqrtval;
    let st = 8.0 * k.g_star * sqrtval;
    let kn = 4.0 / 3.0 * k.e_star * sqrtval;
    let kt = st;
    let gamman = k.damp * (sn * c.meff).sqrt();
    let gammat = k.damp * (st * c.meff).sqrt();
    let fn_elastic = kn * delta;
    let fnorm = fn_elastic - gamman * vn;
    let mut force = n * fnorm;

    // Cohesion (SJKR): attractive ED·A along n while overlapping.
    if k.ed > 0.0 {
        let area = if c.wall {
            std::f64::consts::PI * (2.0 * c.ri * delta - delta * delta)
        } else {
            let r2 = c.r * c.r;
            let sum = c.ri + c.rj;
            let dif = c.ri - c.rj;
            let a2 = (sum * sum - r2) * (r2 - dif * dif) / (4.0 * r2);
            std::f64::consts::PI * a2
        };
        force -= n * (k.ed * area);
    }

    // Tangential model (history).
    let cri = c.ri - 0.5 * delta;
    let crj = if c.wall { 0.0 } else { c.rj - 0.5 * delta };
    let wr = c.wi * cri + c.wj * crj;
    let vtr = vt - wr.cross(&n);
    *s += vtr * dt;
    let rsht = s.dot(&n);
    *s -= n * rsht;
    let mut ft = -*s * kt;
    let shrmag = s.norm();
    let ft_shear = kt * shrmag;
    let ft_friction = k.mu * fnorm.abs();
    if ft_shear > ft_friction {
        if shrmag != 0.0 {
            let ratio = ft_friction / ft_shear;
            ft *= ratio;
            *s = -ft / kt;
        } else {
            ft = Vec3::zeros();
        }
    } else {
        ft -= vtr * gammat;
    }
    force += ft;
    let tor = n.cross(&ft);
    let mut torque_i = -tor * cri;
    let mut torque_j = -tor * crj;

    // Rolling friction (CDT).
    if k.mu_r > 0.0 {
        let wrel = if c.wall { c.wi } else { c.wi - c.wj };
        let wmag = wrel.norm();
        if wmag > 0.0 {
            let mut mr = wrel * (k.mu_r * fn_elastic * c.reff / wmag);
            let along = mr.dot(&n);
            mr -= n * along;
            torque_i -= mr;
            torque_j += mr;
        }
    }
    ContactOutput {
        force,
        torque_i,
        torque_j,
        normal_force: fnorm,
    }
}

/// Sphere–sphere contact. Returns `None` (and resets the history) when the
/// spheres do not overlap.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn pair_contact(
    xi: &Vec3,
    xj: &Vec3,
    vi: &Vec3,
    vj: &Vec3,
    wi: &Vec3,
    wj: &Vec3,
    ri: f64,
    rj: f64,
    mi: f64,
    mj: f64,
    k: &PairCoeffs,
    s: &mut Vec3,
    dt: f64,
) -> Option<ContactOutput> {
    let d = xi - xj;
    let r2 = d.norm_squared();
    let rs = ri + rj;
    if r2 >= rs * rs {
        // Reset the history only when set: most listed pairs never touch, and
        // not writing keeps their cache lines clean.
        if *s != Vec3::zeros() {
            *s = Vec3::zeros();
        }
        return None;
    }
    let r = r2.sqrt();
    if r == 0.0 {
        // Coincident centres have no normal; the spheres of one body never meet
        // and insertion prevents overlap, so skip rather than divide by zero.
        return None;
    }
    let n = d / r;
    let input = ContactInput {
        n,
        delta: rs - r,
        r,
        ri,
        rj,
        reff: ri * rj / rs,
        meff: mi * mj / (mi + mj),
        vrel: vi - vj,
        wi: *wi,
        wj: *wj,
        wall: false,
    };
    Some(contact_force(&input, k, s, dt))
}
