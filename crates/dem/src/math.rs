//! Small vector and quaternion helpers used by the integrator.
//!
//! Quaternions are stored as `[w, x, y, z]` and rotate body-frame vectors into
//! the world frame. The update follows LAMMPS/LIGGGHTS `MathExtra` (used by
//! `fix multisphere`) so that the embedded engine integrates rotation the same
//! way LIGGGHTS does (contact-model.md, "Clumps": Richardson scheme).

use std::ops::{Add, Div, Mul, Neg, Sub};

use nalgebra::{Matrix3, Vector3};

/// The vector type used throughout the engine (SI units).
pub type Vec3 = Vector3<f64>;
/// A 3×3 matrix (inertia tensors, rotation matrices).
pub type Mat3 = Matrix3<f64>;
/// A unit quaternion `[w, x, y, z]` rotating body-frame vectors into the world frame.
pub type Quat = [f64; 4];

/// The identity rotation.
pub const QUAT_IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// Normalises a quaternion (LAMMPS `qnormalize`).
#[inline]
pub fn qnormalize(q: &mut Quat) {
    let norm = 1.0 / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    q[0] *= norm;
    q[1] *= norm;
    q[2] *= norm;
    q[3] *= norm;
}

/// Hamilton product `a * b`.
#[inline]
pub fn qmul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The quaternion of a rotation by `angle` (radians) about unit `axis`.
pub fn quat_from_axis_angle(axis: &Vec3, angle: f64) -> Quat {
    let a = axis.normalize();
    let (s, c) = (0.5 * angle).sin_cos();
    [c, a.x * s, a.y * s, a.z * s]
}

/// Rotation matrix of a unit quaternion (LAMMPS `quat_to_mat`).
#[inline]
pub fn quat_to_mat(q: &Quat) -> Mat3 {
    let w2 = q[0] * q[0];
    let i2 = q[1] * q[1];
    let j2 = q[2] * q[2];
    let k2 = q[3] * q[3];
    let twoij = 2.0 * q[1] * q[2];
    let twoik = 2.0 * q[1] * q[3];
    let twojk = 2.0 * q[2] * q[3];
    let twoiw = 2.0 * q[1] * q[0];
    let twojw = 2.0 * q[2] * q[0];
    let twokw = 2.0 * q[3] * q[0];
    Mat3::new(
        w2 + i2 - j2 - k2,
        twoij - twokw,
        twojw + twoik,
        twoij + twokw,
        w2 - i2 + j2 - k2,
        twojk - twoiw,
        twoik - twojw,
        twojk + twoiw,
        w2 - i2 - j2 + k2,
    )
}

/// Quaternion of a proper rotation matrix (Shepperd's method).
pub fn mat_to_quat(m: &Mat3) -> Quat {
    let tr = m[(0, 0)] + m[(1, 1)] + m[(2, 2)];
    let mut q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[(2, 1)] - m[(1, 2)]) / s,
            (m[(0, 2)] - m[(2, 0)]) / s,
            (m[(1, 0)] - m[(0, 1)]) / s,
        ]
    } else if m[(0, 0)] > m[(1, 1)] && m[(0, 0)] > m[(2, 2)] {
        let s = (1.0 + m[(0, 0)] - m[(1, 1)] - m[(2, 2)]).sqrt() * 2.0;
        [
            (m[(2, 1)] - m[(1, 2)]) / s,
            0.25 * s,
            (m[(0, 1)] + m[(1, 0)]) / s,
            (m[(0, 2)] + m[(2, 0)]) / s,
        ]
    } else if m[(1, 1)] > m[(2, 2)] {
        let s = (1.0 + m[(1, 1)] - m[(0, 0)] - m[(2, 2)]).sqrt() * 2.0;
        [
            (m[(0, 2)] - m[(2, 0)]) / s,
            (m[(0, 1)] + m[(1, 0)]) / s,
            0.25 * s,
            (m[(1, 2)] + m[(2, 1)]) / s,
        ]
    } else {
        let s = (1.0 + m[(2, 2)] - m[(0, 0)] - m[(1, 1)]).sqrt() * 2.0;
        [
            (m[(1, 0)] - m[(0, 1)]) / s,
            (m[(0, 2)] + m[(2, 0)]) / s,
            (m[(1, 2)] + m[(2, 1)]) / s,
            0.25 * s,
        ]
    };
    qnormalize(&mut q);
    q
}

/// `(0, w) * q` (LAMMPS `vecquat`).
#[inline]
fn vecquat(a: &Vec3, b: &Quat) -> Quat {
    [
        -a[0] * b[1] - a[1] * b[2] - a[2] * b[3],
        b[0] * a[0] + a[1] * b[3] - a[2] * b[2],
        b[0] * a[1] + a[2] * b[1] - a[0] * b[3],
        b[0] * a[2] + a[0] * b[2] - a[1] * b[1],
    ]
}

/// Angular velocity (world frame) from angular momentum `m` (world frame),
/// orientation `q` and principal moments `moments` (LAMMPS `mq_to_omega`).
/// A zero moment gives zero angular velocity about that axis.
#[inline]
pub fn mq_to_omega(m: &Vec3, q: &Quat, moments: &Vec3) -> Vec3 {
    mq_to_omega_rot(m, &quat_to_mat(q), moments)
}

/// [`mq_to_omega`] with the rotation matrix of `q` already computed.
#[inline]
pub fn mq_to_omega_rot(m: &Vec3, rot: &Mat3, moments: &Vec3) -> Vec3 {
    let mut wbody = rot.transpose() * m;
    for k in 0..3 {
        wbody[k] = if moments[k] == 0.0 {
            0.0
        } else {
            wbody[k] / moments[k]
        };
    }
    rot * wbody
}

/// [`mq_to_omega_rot`] with inverse principal moments (0 where a moment is 0):
/// the hot loops multiply instead of dividing.
#[inline]
pub fn mq_to_omega_inv(m: &Vec3, rot: &Mat3, inv_moments: &Vec3) -> Vec3 {
    let wbody = rot.transpose() * m;
    rot * wbody.component_mul(inv_moments)
}

/// Inverse principal moments, 0 where a moment is 0 (LAMMPS gives zero
/// angular velocity about an axis without inertia).
#[inline]
pub fn inverse_moments(moments: &Vec3) -> Vec3 {
    moments.map(|m| if m == 0.0 { 0.0 } else { 1.0 / m })
}

/// [`richardson`] with inverse principal moments.
#[inline]
pub fn richardson_inv(q: &mut Quat, m: &Vec3, w: &Vec3, inv_moments: &Vec3, dtq: f64) -> Vec3 {
    let wq = vecquat(w, q);
    let mut qfull = [
        q[0] + dtq * wq[0],
        q[1] + dtq * wq[1],
        q[2] + dtq * wq[2],
        q[3] + dtq * wq[3],
    ];
    qnormalize(&mut qfull);
    let mut qhalf = [
        q[0] + 0.5 * dtq * wq[0],
        q[1] + 0.5 * dtq * wq[1],
        q[2] + 0.5 * dtq * wq[2],
        q[3] + 0.5 * dtq * wq[3],
    ];
    qnormalize(&mut qhalf);
    let w_half = mq_to_omega_inv(m, &quat_to_mat(&qhalf), inv_moments);
    let wq = vecquat(&w_half, &qhalf);
    qhalf[0] += 0.5 * dtq * wq[0];
    qhalf[1] += 0.5 * dtq * wq[1];
    qhalf[2] += 0.5 * dtq * wq[2];
    qhalf[3] += 0.5 * dtq * wq[3];
    qnormalize(&mut qhalf);
    q[0] = 2.0 * qhalf[0] - qfull[0];
    q[1] = 2.0 * qhalf[1] - qfull[1];
    q[2] = 2.0 * qhalf[2] - qfull[2];
    q[3] = 2.0 * qhalf[3] - qfull[3];
    qnormalize(q);
    w_half
}

/// Richardson quaternion update over `dtq = dt/2` (LAMMPS `MathExtra::richardson`,
/// used by `fix multisphere`): a full Euler step and two half steps, then the
/// extrapolation `2 q_half − q_full`. Returns the updated angular velocity at the
/// half step as LAMMPS does.
pub fn richardson(q: &mut Quat, m: &Vec3, w: &Vec3, moments: &Vec3, dtq: f64) -> Vec3 {
    let wq = vecquat(w, q);
    let mut qfull = [
        q[0] + dtq * wq[0],
        q[1] + dtq * wq[1],
        q[2] + dtq * wq[2],
        q[3] + dtq * wq[3],
    ];
    qnormalize(&mut qfull);
    let mut qhalf = [
        q[0] + 0.5 * dtq * wq[0],
        q[1] + 0.5 * dtq * wq[1],
        q[2] + 0.5 * dtq * wq[2],
        q[3] + 0.5 * dtq * wq[3],
    ];
    qnormalize(&mut qhalf);
    let w_half = mq_to_omega(m, &qhalf, moments);
    let wq = vecquat(&w_half, &qhalf);
    qhalf[0] += 0.5 * dtq * wq[0];
    qhalf[1] += 0.5 * dtq * wq[1];
    qhalf[2] += 0.5 * dtq * wq[2];
    qhalf[3] += 0.5 * dtq * wq[3];
    qnormalize(&mut qhalf);
    q[0] = 2.0 * qhalf[0] - qfull[0];
    q[1] = 2.0 * qhalf[1] - qfull[1];
    q[2] = 2.0 * qhalf[2] - qfull[2];
    q[3] = 2.0 * qhalf[3] - qfull[3];
    qnormalize(q);
    w_half
}

/// The arithmetic the rotation kernel needs: implemented by `f64` and by
/// [`Lanes`], so that the one kernel [`rotate_first_half`] serves a single
/// body and several bodies at once with the same operations in the same order.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// The value `v` in every lane.
    fn splat(v: f64) -> Self;
    /// Correctly rounded square root (IEEE 754, the same bits in every lane form).
    fn sqrt(self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// Per-lane truth values.
    type Mask: Copy;
    /// `self > o` per lane.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self != o` per lane.
    fn ne(self, o: Self) -> Self::Mask;
    /// `a && b` per lane.
    fn mask_and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `if m { a } else { b }` per lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    type Mask = bool;
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn ne(self, o: f64) -> bool {
        self != o
    }
    #[inline(always)]
    fn mask_and(a: bool, b: bool) -> bool {
        a && b
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m { a } else { b }
    }
}

/// `N` independent f64 values operated on together, lane by lane.
///
/// The Richardson update of one body is a long chain of dependent square
/// roots and divisions (four normalisations), so one body at a time leaves
/// the CPU waiting on latency; `N` bodies side by side give it `N`
/// independent chains (and let the compiler use packed SIMD instructions).
/// Each lane computes exactly what the scalar code computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lanes<const N: usize>(pub [f64; N]);

macro_rules! lanes_binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Lanes<N> {
            type Output = Lanes<N>;
            #[inline(always)]
            fn $f(self, o: Lanes<N>) -> Lanes<N> {
                Lanes(std::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanes_binop!(Add, add, +);
lanes_binop!(Sub, sub, -);
lanes_binop!(Mul, mul, *);
lanes_binop!(Div, div, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Lanes<N>;
    #[inline(always)]
    fn neg(self) -> Lanes<N> {
        Lanes(std::array::from_fn(|l| -self.0[l]))
    }
}

impl<const N: usize> Real for Lanes<N> {
    #[inline(always)]
    fn splat(v: f64) -> Lanes<N> {
        Lanes([v; N])
    }
    #[inline(always)]
    fn sqrt(self) -> Lanes<N> {
        Lanes(std::array::from_fn(|l| self.0[l].sqrt()))
    }
    #[inline(always)]
    fn abs(self) -> Lanes<N> {
        Lanes(std::array::from_fn(|l| self.0[l].abs()))
    }
    type Mask = [bool; N];
    #[inline(always)]
    fn gt(self, o: Lanes<N>) -> [bool; N] {
        std::array::from_fn(|l| self.0[l] > o.0[l])
    }
    #[inline(always)]
    fn ne(self, o: Lanes<N>) -> [bool; N] {
        std::array::from_fn(|l| self.0[l] != o.0[l])
    }
    #[inline(always)]
    fn mask_and(a: [bool; N], b: [bool; N]) -> [bool; N] {
        std::array::from_fn(|l| a[l] && b[l])
    }
    #[inline(always)]
    fn select(m: [bool; N], a: Lanes<N>, b: Lanes<N>) -> Lanes<N> {
        Lanes(std::array::from_fn(|l| if m[l] { a.0[l] } else { b.0[l] }))
    }
}

/// A column-major 3×3 matrix of [`Real`]s (nalgebra's storage order:
/// element (r, c) at `3 c + r`).
pub type RMat<T> = [T; 9];

#[inline(always)]
fn r_qnormalize<T: Real>(q: [T; 4]) -> [T; 4] {
    let norm = T::splat(1.0) / (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] * norm, q[1] * norm, q[2] * norm, q[3] * norm]
}

/// [`quat_to_mat`] on [`Real`]s.
#[inline(always)]
pub(crate) fn r_quat_to_mat<T: Real>(q: &[T; 4]) -> RMat<T> {
    let two = T::splat(2.0);
    let w2 = q[0] * q[0];
    let i2 = q[1] * q[1];
    let j2 = q[2] * q[2];
    let k2 = q[3] * q[3];
    let twoij = two * q[1] * q[2];
    let twoik = two * q[1] * q[3];
    let twojk = two * q[2] * q[3];
    let twoiw = two * q[1] * q[0];
    let twojw = two * q[2] * q[0];
    let twokw = two * q[3] * q[0];
    [
        w2 + i2 - j2 - k2,
        twoij + twokw,
        twoik - twojw,
        twoij - twokw,
        w2 - i2 + j2 - k2,
        twojk + twoiw,
        twojw + twoik,
        twojk - twoiw,
        w2 - i2 - j2 + k2,
    ]
}

/// [`mq_to_omega_inv`] on [`Real`]s, with nalgebra's summation order
/// (column by column) so that both give the same bits.
#[inline(always)]
fn r_mq_to_omega_inv<T: Real>(m: &[T; 3], rot: &RMat<T>, inv: &[T; 3]) -> [T; 3] {
    // Rᵀ m: component i is column i of R dotted with m.
    let wb: [T; 3] = std::array::from_fn(|i| {
        (rot[3 * i] * m[0] + rot[3 * i + 1] * m[1] + rot[3 * i + 2] * m[2]) * inv[i]
    });
    std::array::from_fn(|r| rot[r] * wb[0] + rot[3 + r] * wb[1] + rot[6 + r] * wb[2])
}

#[inline(always)]
fn r_vecquat<T: Real>(a: &[T; 3], b: &[T; 4]) -> [T; 4] {
    [
        -a[0] * b[1] - a[1] * b[2] - a[2] * b[3],
        b[0] * a[0] + a[1] * b[3] - a[2] * b[2],
        b[0] * a[1] + a[2] * b[1] - a[0] * b[3],
        b[0] * a[2] + a[0] * b[2] - a[1] * b[1],
    ]
}

/// The rotational part of LIGGGHTS `fix multisphere` initial_integrate for a
/// body whose angular momentum `l` has already received its half kick:
/// ω from L with the old rotation matrix `rot` (`mq_to_omega`), the
/// Richardson update of `q` over `dtq` = Δt/2 ([`richardson`]), and the new
/// rotation matrix. Returns (new q, ω at the half step, new rotation matrix).
#[inline(always)]
pub fn rotate_first_half<T: Real>(
    q: &[T; 4],
    l: &[T; 3],
    rot: &RMat<T>,
    inv: &[T; 3],
    dtq: T,
) -> ([T; 4], [T; 3], RMat<T>) {
    let w = r_mq_to_omega_inv(l, rot, inv);
    let wq = r_vecquat(&w, q);
    let half = T::splat(0.5) * dtq;
    let qfull = r_qnormalize(std::array::from_fn(|k| q[k] + dtq * wq[k]));
    let qhalf = r_qnormalize(std::array::from_fn(|k| q[k] + half * wq[k]));
    let w_half = r_mq_to_omega_inv(l, &r_quat_to_mat(&qhalf), inv);
    let wq = r_vecquat(&w_half, &qhalf);
    let qhalf = r_qnormalize(std::array::from_fn(|k| qhalf[k] + half * wq[k]));
    let two = T::splat(2.0);
    let qn = r_qnormalize(std::array::from_fn(|k| two * qhalf[k] - qfull[k]));
    (qn, w_half, r_quat_to_mat(&qn))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quat_matrix_round_trip() {
        let q = quat_from_axis_angle(&Vec3::new(1.0, 2.0, -0.5), 1.234);
        let m = quat_to_mat(&q);
        let q2 = mat_to_quat(&m);
        let m2 = quat_to_mat(&q2);
        assert!((m - m2).norm() < 1e-12);
        assert!((m * m.transpose() - Mat3::identity()).norm() < 1e-12);
    }

    #[test]
    fn free_rotation_about_principal_axis_keeps_rate() {
        // A body spinning about a principal axis keeps its angular velocity: the
        // Richardson update must reproduce angle = ω t to high accuracy.
        let moments = Vec3::new(1.0, 2.0, 3.0);
        let mut q = QUAT_IDENTITY;
        let m = Vec3::new(0.0, 0.0, 3.0 * 10.0);
        let dt = 1e-4;
        for _ in 0..1000 {
            let w = mq_to_omega(&m, &q, &moments);
            richardson(&mut q, &m, &w, &moments, 0.5 * dt);
        }
        let angle = 2.0 * q[3].atan2(q[0]);
        // Richardson extrapolation is second order: the phase error after ω t = 1 rad is
        // about (ω Δt)² ω t / 24 = (1e-3)² / 24 ≈ 4e-8 rad; allow 1e-7.
        assert!((angle - 1.0).abs() < 1e-7, "angle {angle}");
    }
}
