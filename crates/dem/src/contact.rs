//! The contact laws, exactly as contact-model.md writes LIGGGHTS 3.8's
//! `hertz / tangential history / rolling_friction cdt / cohesion sjkr`.
//!
//! One function computes one contact (sphere–sphere or sphere–wall) from the
//! geometry, the kinematics, the pair coefficients and the tangential spring
//! history; evaluation order is LIGGGHTS's: surface → normal → cohesion →
//! tangential → rolling (contact-model.md, "Cohesion / adhesion, SJKR").

use crate::material::PairCoeffs;
use crate::math::{Lanes, Real, Vec3};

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

/// The pair coefficients of [`PairCoeffs`] as [`Real`]s (one set per lane).
#[derive(Clone, Copy, Debug)]
pub struct CoeffsR<T> {
    /// E*.
    pub e_star: T,
    /// G*.
    pub g_star: T,
    /// Damping factor −2 sqrt(5/6) β.
    pub damp: T,
    /// Sliding friction μ.
    pub mu: T,
    /// Rolling friction μ_r.
    pub mu_r: T,
    /// Cohesion energy density ED.
    pub ed: T,
}

impl CoeffsR<f64> {
    /// The scalar form of `k`.
    #[inline(always)]
    pub fn from_coeffs(k: &PairCoeffs) -> CoeffsR<f64> {
        CoeffsR {
            e_star: k.e_star,
            g_star: k.g_star,
            damp: k.damp,
            mu: k.mu,
            mu_r: k.mu_r,
            ed: k.ed,
        }
    }
}

impl<const N: usize> CoeffsR<Lanes<N>> {
    /// Lane l holds `k[l]`.
    #[inline(always)]
    pub fn gather(k: [&PairCoeffs; N]) -> CoeffsR<Lanes<N>> {
        CoeffsR {
            e_star: Lanes(std::array::from_fn(|l| k[l].e_star)),
            g_star: Lanes(std::array::from_fn(|l| k[l].g_star)),
            damp: Lanes(std::array::from_fn(|l| k[l].damp)),
            mu: Lanes(std::array::from_fn(|l| k[l].mu)),
            mu_r: Lanes(std::array::from_fn(|l| k[l].mu_r)),
            ed: Lanes(std::array::from_fn(|l| k[l].ed)),
        }
    }
}

/// [`ContactInput`] on [`Real`]s (vectors as `[x, y, z]`); the wall flag is
/// the const parameter of [`contact_force_r`].
#[derive(Clone, Copy, Debug)]
pub struct ContactInputR<T> {
    /// Unit normal from the partner to sphere i.
    pub n: [T; 3],
    /// Overlap δ.
    pub delta: T,
    /// Pair: centre distance r.
    pub r: T,
    /// Radius of i.
    pub ri: T,
    /// Radius of j (0 for a wall).
    pub rj: T,
    /// R*.
    pub reff: T,
    /// m*.
    pub meff: T,
    /// Velocity of i minus that of the partner.
    pub vrel: [T; 3],
    /// Angular velocity of i.
    pub wi: [T; 3],
    /// Angular velocity of j (zero for a wall).
    pub wj: [T; 3],
}

/// [`ContactOutput`] on [`Real`]s.
#[derive(Clone, Copy, Debug)]
pub struct ContactOutputR<T> {
    /// Total force on i.
    pub force: [T; 3],
    /// Torque on i.
    pub torque_i: [T; 3],
    /// Torque on j.
    pub torque_j: [T; 3],
    /// F_n before cohesion.
    pub normal_force: T,
}

#[inline(always)]
fn dot<T: Real>(a: &[T; 3], b: &[T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross<T: Real>(a: &[T; 3], b: &[T; 3]) -> [T; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn v3<T: Real>(f: impl Fn(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

#[inline(always)]
fn sel3<T: Real>(m: T::Mask, a: [T; 3], b: [T; 3]) -> [T; 3] {
    v3(|k| T::select(m, a[k], b[k]))
}

/// The contact law of [`contact_force`] on [`Real`]s: the branches of the
/// scalar law become lane-wise selections of the same values, so every lane
/// gets exactly the bits the scalar law gives (the scalar law is this
/// function with `T = f64`).
#[inline(always)]
pub fn contact_force_r<T: Real, const WALL: bool>(
    c: &ContactInputR<T>,
    k: &CoeffsR<T>,
    s: &mut [T; 3],
    dt: T,
) -> ContactOutputR<T> {
    let n = c.n;
    let delta = c.delta;
    let zero = T::splat(0.0);
    // Normal model (Hertz).
    let vn = dot(&c.vrel, &n);
    let vt = v3(|k| c.vrel[k] - n[k] * vn);
    let sqrtval = (c.reff * delta).sqrt();
    let sn = T::splat(2.0) * k.e_star * sqrtval;
    let st = T::splat(8.0) * k.g_star * sqrtval;
    let kn = T::splat(4.0 / 3.0) * k.e_star * sqrtval;
    let kt = st;
    let gamman = k.damp * (sn * c.meff).sqrt();
    let gammat = k.damp * (st * c.meff).sqrt();
    let fn_elastic = kn * delta;
    let fnorm = fn_elastic - gamman * vn;
    let mut force = v3(|k| n[k] * fnorm);

    // Cohesion (SJKR): attractive ED·A along n while overlapping.
    let pi = T::splat(std::f64::consts::PI);
    let area = if WALL {
        pi * (T::splat(2.0) * c.ri * delta - delta * delta)
    } else {
        let r2 = c.r * c.r;
        let sum = c.ri + c.rj;
        let dif = c.ri - c.rj;
        let a2 = (sum * sum - r2) * (r2 - dif * dif) / (T::splat(4.0) * r2);
        pi * a2
    };
    let coh = k.ed * area;
    force = sel3(k.ed.gt(zero), v3(|j| force[j] - n[j] * coh), force);

    // Tangential model (history).
    let half = T::splat(0.5);
    let cri = c.ri - half * delta;
    let crj = if WALL { zero } else { c.rj - half * delta };
    let wr = v3(|k| c.wi[k] * cri + c.wj[k] * crj);
    let wrxn = cross(&wr, &n);
    let vtr = v3(|k| vt[k] - wrxn[k]);
    let s1 = v3(|k| s[k] + vtr[k] * dt);
    let rsht = dot(&s1, &n);
    let s2 = v3(|k| s1[k] - n[k] * rsht);
    let ft0 = v3(|k| -s2[k] * kt);
    let shrmag = dot(&s2, &s2).sqrt();
    let ft_shear = kt * shrmag;
    let ft_friction = k.mu * fnorm.abs();
    let slip = ft_shear.gt(ft_friction);
    let moving = shrmag.ne(zero);
    let ratio = ft_friction / ft_shear;
    let ft_slip = v3(|k| ft0[k] * ratio);
    let s_slip = v3(|k| -ft_slip[k] / kt);
    let ft_stick = v3(|k| ft0[k] - vtr[k] * gammat);
    let ft = sel3(slip, sel3(moving, ft_slip, [zero; 3]), ft_stick);
    *s = sel3(T::mask_and(slip, moving), s_slip, s2);
    let force = v3(|k| force[k] + ft[k]);
    let tor = cross(&n, &ft);
    let torque_i = v3(|k| -tor[k] * cri);
    let torque_j = v3(|k| -tor[k] * crj);

    // Rolling friction (CDT).
    let wrel = if WALL {
        c.wi
    } else {
        v3(|k| c.wi[k] - c.wj[k])
    };
    let wmag = dot(&wrel, &wrel).sqrt();
    let scale = k.mu_r * fn_elastic * c.reff / wmag;
    let mr0 = v3(|k| wrel[k] * scale);
    let along = dot(&mr0, &n);
    let mr = v3(|k| mr0[k] - n[k] * along);
    let rolling = T::mask_and(k.mu_r.gt(zero), wmag.gt(zero));
    ContactOutputR {
        force,
        torque_i: sel3(rolling, v3(|k| torque_i[k] - mr[k]), torque_i),
        torque_j: sel3(rolling, v3(|k| torque_j[k] + mr[k]), torque_j),
        normal_force: fnorm,
    }
}

#[inline(always)]
fn arr(v: &Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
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
    let input = ContactInputR {
        n: arr(&c.n),
        delta: c.delta,
        r: c.r,
        ri: c.ri,
        rj: c.rj,
        reff: c.reff,
        meff: c.meff,
        vrel: arr(&c.vrel),
        wi: arr(&c.wi),
        wj: arr(&c.wj),
    };
    let kc = CoeffsR::from_coeffs(k);
    let mut h = arr(s);
    let o = if c.wall {
        contact_force_r::<f64, true>(&input, &kc, &mut h, dt)
    } else {
        contact_force_r::<f64, false>(&input, &kc, &mut h, dt)
    };
    *s = Vec3::from(h);
    ContactOutput {
        force: Vec3::from(o.force),
        torque_i: Vec3::from(o.torque_i),
        torque_j: Vec3::from(o.torque_j),
        normal_force: o.normal_force,
    }
}

/// The geometry of a sphere pair for [`contact_force_r`]: from the centre
/// offset `d` = x_i − x_j and its squared length `r2` (> 0), as
/// [`pair_contact`] computes it.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn pair_input_r<T: Real>(
    d: [T; 3],
    r2: T,
    vrel: [T; 3],
    wi: [T; 3],
    wj: [T; 3],
    ri: T,
    rj: T,
    mi: T,
    mj: T,
) -> ContactInputR<T> {
    let r = r2.sqrt();
    let rs = ri + rj;
    ContactInputR {
        n: v3(|k| d[k] / r),
        delta: rs - r,
        r,
        ri,
        rj,
        reff: ri * rj / rs,
        meff: mi * mj / (mi + mj),
        vrel,
        wi,
        wj,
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
    if r2 == 0.0 {
        // Coincident centres have no normal; the spheres of one body never meet
        // and insertion prevents overlap, so skip rather than divide by zero.
        return None;
    }
    let input = pair_input_r(
        arr(&d),
        r2,
        arr(&(vi - vj)),
        arr(wi),
        arr(wj),
        ri,
        rj,
        mi,
        mj,
    );
    let mut h = arr(s);
    let o = contact_force_r::<f64, false>(&input, &CoeffsR::from_coeffs(k), &mut h, dt);
    *s = Vec3::from(h);
    Some(ContactOutput {
        force: Vec3::from(o.force),
        torque_i: Vec3::from(o.torque_i),
        torque_j: Vec3::from(o.torque_j),
        normal_force: o.normal_force,
    })
}
