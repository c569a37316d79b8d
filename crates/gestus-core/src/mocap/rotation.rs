//! Rotation maths shared by the BVH reader/writer and the arm features: the
//! six Tait–Bryan Euler orders as BVH means them, the quaternion log map
//! (rotation vectors, paper §3.1 "joint angles"), hemisphere alignment and
//! slerp. Not a streaming stage (no delay).
//!
//! BVH convention: a joint whose rotation channels appear as `Zrotation
//! Yrotation Xrotation` with values (a, b, c) has the local rotation
//! `R = Rz(a)·Ry(b)·Rx(c)` acting on column vectors, i.e. intrinsic Z, then
//! Y', then X''. [`EulerOrder`] names the order in file order (`ZYX` here).
//!
//! Everything is `f64`: converting back to Euler angles near gimbal lock loses
//! about √ε of precision, which in `f32` is ~0.01°, visible in a written BVH;
//! in `f64` it is far below the 6 printed decimals.

use nalgebra::{Quaternion, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// A coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `'X'`, `'Y'` or `'Z'`, as in BVH channel names.
    pub fn letter(self) -> char {
        match self {
            Axis::X => 'X',
            Axis::Y => 'Y',
            Axis::Z => 'Z',
        }
    }

    fn unit(self) -> Unit<Vector3<f64>> {
        match self {
            Axis::X => Vector3::x_axis(),
            Axis::Y => Vector3::y_axis(),
            Axis::Z => Vector3::z_axis(),
        }
    }
}

/// The order of a joint's three rotation channels in file order: `[Z, Y, X]`
/// means `R = Rz(θ₀)·Ry(θ₁)·Rx(θ₂)`. The three axes are distinct (Tait–Bryan);
/// BVH has no proper-Euler (`ZXZ`) joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct EulerOrder([Axis; 3]);

impl EulerOrder {
    pub const XYZ: EulerOrder = EulerOrder([Axis::X, Axis::Y, Axis::Z]);
    pub const XZY: EulerOrder = EulerOrder([Axis::X, Axis::Z, Axis::Y]);
    pub const YXZ: EulerOrder = EulerOrder([Axis::Y, Axis::X, Axis::Z]);
    pub const YZX: EulerOrder = EulerOrder([Axis::Y, Axis::Z, Axis::X]);
    pub const ZXY: EulerOrder = EulerOrder([Axis::Z, Axis::X, Axis::Y]);
    pub const ZYX: EulerOrder = EulerOrder([Axis::Z, Axis::Y, Axis::X]);
    /// All six orders.
    pub const ALL: [EulerOrder; 6] = [
        Self::XYZ,
        Self::XZY,
        Self::YXZ,
        Self::YZX,
        Self::ZXY,
        Self::ZYX,
    ];

    /// The order with these axes, or `None` if two are the same.
    pub fn new(axes: [Axis; 3]) -> Option<Self> {
        let distinct = axes[0] != axes[1] && axes[1] != axes[2] && axes[0] != axes[2];
        distinct.then_some(EulerOrder(axes))
    }

    /// The axes in file order.
    pub fn axes(self) -> [Axis; 3] {
        self.0
    }

    /// `R = R_a0(θ₀)·R_a1(θ₁)·R_a2(θ₂)`.
    pub fn to_quaternion(self, angles_rad: [f64; 3]) -> UnitQuaternion<f64> {
        let [a, b, c] = self.0;
        UnitQuaternion::from_axis_angle(&a.unit(), angles_rad[0])
            * UnitQuaternion::from_axis_angle(&b.unit(), angles_rad[1])
            * UnitQuaternion::from_axis_angle(&c.unit(), angles_rad[2])
    }

    /// The angles `[θ₀, θ₁, θ₂]` with θ₀, θ₂ in (−π, π] and θ₁ in [−π/2, π/2]
    /// such that [`to_quaternion`](Self::to_quaternion) gives `q` back. At
    /// gimbal lock (|θ₁| = π/2) θ₂ is set to 0.
    pub fn from_quaternion(self, q: &UnitQuaternion<f64>) -> [f64; 3] {
        let m = q.to_rotation_matrix().into_inner();
        let [i, j, k] = self.0.map(Axis::index);
        // For a cyclic order (XYZ, YZX, ZXY) the middle sine sits at +m[i][k];
        // for the anticyclic ones the signs flip.
        let s = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
        let cos1 = m[(i, i)].hypot(m[(i, j)]);
        let t1 = (s * m[(i, k)]).atan2(cos1);
        if cos1 > 1e-12 {
            let t0 = (-s * m[(j, k)]).atan2(m[(k, k)]);
            let t2 = (-s * m[(i, j)]).atan2(m[(i, i)]);
            [t0, t1, t2]
        } else {
            let t0 = (s * m[(k, j)]).atan2(m[(j, j)]);
            [t0, t1, 0.0]
        }
    }

    /// Like [`from_quaternion`](Self::from_quaternion) but picks, of the two
    /// Euler solutions and their 2π shifts, the one nearest `near` (the
    /// previous frame's angles), so that written BVH curves do not jump by
    /// 360° and interpolate well in other tools.
    pub fn from_quaternion_near(self, q: &UnitQuaternion<f64>, near: [f64; 3]) -> [f64; 3] {
        let [a, b, c] = self.from_quaternion(q);
        let other = [a + PI, PI - b, c + PI];
        let unwrap = |angles: [f64; 3]| {
            let mut out = angles;
            for (o, n) in out.iter_mut().zip(near) {
                *o += ((n - *o) / TAU).round() * TAU;
            }
            out
        };
        let first = unwrap([a, b, c]);
        let second = unwrap(other);
        let dist = |x: [f64; 3]| {
            x.iter()
                .zip(near)
                .map(|(v, n)| (v - n).powi(2))
                .sum::<f64>()
        };
        if dist(second) < dist(first) {
            second
        } else {
            first
        }
    }
}

/// The rotation vector (axis · angle, radians) of `q` *without* reducing it to
/// the short arc: a quaternion with w < 0 maps to an angle in (π, 2π). With
/// [`align_hemispheres`] this makes a continuous curve over time.
pub fn log_rad(q: &Quaternion<f64>) -> Vector3<f64> {
    let v = q.imag();
    let n = v.norm();
    if n < 1e-12 {
        // Near the identity (w ≈ ±1): angle ≈ 2n/|w|, axis v/n.
        if q.w.abs() < 1e-300 {
            return Vector3::zeros();
        }
        return v * (2.0 / q.w);
    }
    v * (2.0 * n.atan2(q.w) / n)
}

/// Flips signs so that each quaternion is in the same 4-D hemisphere as the
/// one before it (and the first has w ≥ 0). The rotations are unchanged.
pub fn align_hemispheres(qs: &mut [UnitQuaternion<f64>]) {
    let mut prev: Option<Quaternion<f64>> = None;
    for q in qs.iter_mut() {
        let flip = match prev {
            Some(p) => p.coords.dot(&q.coords) < 0.0,
            None => q.w < 0.0,
        };
        if flip {
            *q = UnitQuaternion::new_unchecked(-q.into_inner());
        }
        prev = Some(q.into_inner());
    }
}

/// Spherical linear interpolation along the shorter arc, `t` in [0, 1].
/// Falls back to normalised lerp when the two are within ~2.6° of each other,
/// where slerp's `sin θ` denominator loses precision.
pub fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, t: f64) -> UnitQuaternion<f64> {
    let qa = a.into_inner().coords;
    let mut qb = b.into_inner().coords;
    let mut dot = qa.dot(&qb);
    if dot < 0.0 {
        qb = -qb;
        dot = -dot;
    }
    let coords = if dot > 0.9995 {
        qa * (1.0 - t) + qb * t
    } else {
        let theta = dot.min(1.0).acos();
        let s = theta.sin();
        qa * (((1.0 - t) * theta).sin() / s) + qb * ((t * theta).sin() / s)
    };
    UnitQuaternion::from_quaternion(Quaternion::from(coords))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn wrap(a: f64) -> f64 {
        let w = a.rem_euclid(TAU);
        if w > PI {
            w - TAU
        } else {
            w
        }
    }

    /// The angle between two rotations, precise near zero (unlike acos).
    fn ang(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        let d = a.inverse() * b;
        2.0 * d.imag().norm().atan2(d.w.abs())
    }

    fn order() -> impl Strategy<Value = EulerOrder> {
        (0usize..6).prop_map(|i| EulerOrder::ALL[i])
    }

    #[test]
    fn zyx_is_rz_ry_rx_on_column_vectors() {
        let (a, b, c) = (0.3, -0.7, 1.1);
        let q = EulerOrder::ZYX.to_quaternion([a, b, c]);
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), a);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), b);
        let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), c);
        let m = (rz * ry * rx).into_inner();
        assert!((q.to_rotation_matrix().into_inner() - m).abs().max() < 1e-12);
        // A 90° Zrotation alone turns +X into +Y.
        let qz = EulerOrder::ZYX.to_quaternion([PI / 2.0, 0.0, 0.0]);
        assert!((qz * Vector3::x() - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn gimbal_lock_still_reproduces_the_rotation() {
        for order in EulerOrder::ALL {
            for mid in [PI / 2.0, -PI / 2.0] {
                let q = order.to_quaternion([0.4, mid, -0.9]);
                let back = order.to_quaternion(order.from_quaternion(&q));
                assert!(ang(&q, &back) < 1e-6, "{order:?} {mid}");
            }
        }
    }

    #[test]
    fn log_of_aligned_sequence_is_continuous_past_pi() {
        let axis = Vector3::z_axis();
        let mut qs: Vec<_> = (0..100)
            .map(|i| UnitQuaternion::from_axis_angle(&axis, i as f64 * 0.05))
            .collect();
        align_hemispheres(&mut qs);
        for w in qs.windows(2) {
            let d = log_rad(&w[1].into_inner()) - log_rad(&w[0].into_inner());
            assert!((d.norm() - 0.05).abs() < 1e-9);
        }
    }

    #[test]
    fn slerp_hits_ends_and_midpoint() {
        let a = UnitQuaternion::identity();
        let b = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 1.0);
        assert!(ang(&slerp(&a, &b, 0.0), &a) < 1e-9);
        assert!(ang(&slerp(&a, &b, 1.0), &b) < 1e-9);
        let mid = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
        assert!(ang(&slerp(&a, &b, 0.5), &mid) < 1e-9);
        // The other sign of b is the same rotation: still the short way.
        let nb = UnitQuaternion::new_unchecked(-b.into_inner());
        assert!(ang(&slerp(&a, &nb, 0.5), &mid) < 1e-9);
    }

    proptest! {
        #[test]
        fn euler_quat_euler_round_trips(
            order in order(),
            a in -179.0f64..179.0,
            b in -85.0f64..85.0,
            c in -179.0f64..179.0,
        ) {
            let angles = [a.to_radians(), b.to_radians(), c.to_radians()];
            let back = order.from_quaternion(&order.to_quaternion(angles));
            for (x, y) in angles.iter().zip(back) {
                prop_assert!(wrap(x - y).abs() < 1e-9, "{order:?} {angles:?} -> {back:?}");
            }
        }

        #[test]
        fn quat_euler_quat_round_trips(
            order in order(),
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0, w in -1.0f64..1.0,
        ) {
            let v = nalgebra::Vector4::new(x, y, z, w);
            prop_assume!(v.norm() > 0.1);
            let q = UnitQuaternion::from_quaternion(Quaternion::from(v));
            let back = order.to_quaternion(order.from_quaternion(&q));
            prop_assert!(ang(&q, &back) < 1e-6);
        }

        #[test]
        fn nearest_solution_is_the_same_rotation(
            order in order(),
            a in -3.0f64..3.0, b in -1.5f64..1.5, c in -3.0f64..3.0,
            na in -7.0f64..7.0, nb in -4.0f64..4.0, nc in -7.0f64..7.0,
        ) {
            let q = order.to_quaternion([a, b, c]);
            let near = order.from_quaternion_near(&q, [na, nb, nc]);
            prop_assert!(ang(&q, &order.to_quaternion(near)) < 1e-9);
        }
    }
}
