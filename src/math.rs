//! Scalar and geometric aliases, and the one place that converts between nalgebra and glam.
//!
//! The crate uses nalgebra types end to end. parry3d-f64 0.31 is built on glam 0.33, so every
//! call into parry converts at this boundary (a plain copy of three `f64`s).

use nalgebra as na;

/// parry's vector type (glam `DVec3`).
pub type GVec = parry3d_f64::math::Vector;

/// The scalar type: every length in metres, every angle in radians.
pub type Real = f64;
/// A 3-D column vector.
pub type Vec3 = na::Vector3<Real>;
/// A 3-D point.
pub type Point3 = na::Point3<Real>;
/// A 3×3 matrix.
pub type Mat3 = na::Matrix3<Real>;
/// A rigid transform (rotation then translation).
pub type Iso3 = na::Isometry3<Real>;
/// A unit quaternion.
pub type UnitQuat = na::UnitQuaternion<Real>;

/// nalgebra point → glam vector, for parry.
#[inline]
pub fn to_glam(p: &Point3) -> GVec {
    GVec::new(p.x, p.y, p.z)
}

/// nalgebra vector → glam vector, for parry.
#[inline]
pub fn vec_to_glam(v: &Vec3) -> GVec {
    GVec::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra point.
#[inline]
pub fn point_from_glam(v: GVec) -> Point3 {
    Point3::new(v.x, v.y, v.z)
}

/// glam vector → nalgebra vector.
#[inline]
pub fn vec_from_glam(v: GVec) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
#[inline]
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Rotation from roll-pitch-yaw with R = Rz(yaw)·Ry(pitch)·Rx(roll), the URDF and SDFormat convention.
#[inline]
pub fn rotation_from_rpy(roll: Real, pitch: Real, yaw: Real) -> UnitQuat {
    UnitQuat::from_euler_angles(roll, pitch, yaw)
}

/// A transform from `x y z roll pitch yaw`, the URDF `<origin>` and SDFormat `<pose>` convention.
pub fn iso_from_xyz_rpy(xyz: [Real; 3], rpy: [Real; 3]) -> Iso3 {
    Iso3::from_parts(
        na::Translation3::new(xyz[0], xyz[1], xyz[2]),
        rotation_from_rpy(rpy[0], rpy[1], rpy[2]),
    )
}

/// nalgebra isometry → parry pose.
pub fn iso_to_parry(iso: &Iso3) -> parry3d_f64::math::Pose {
    let q = iso.rotation.quaternion();
    parry3d_f64::math::Pose::from_parts(
        vec_to_glam(&iso.translation.vector),
        parry3d_f64::math::Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// The coordinate axis least aligned with `n` (smallest |n_k|, lowest k on ties): the seed of
/// a tangent basis, at least √(2/3) away from parallel to a unit `n`.
pub fn least_aligned_axis(n: &Vec3) -> Vec3 {
    let a = n.abs();
    if a.x <= a.y && a.x <= a.z {
        Vec3::x()
    } else if a.y <= a.z {
        Vec3::y()
    } else {
        Vec3::z()
    }
}

/// The representative of `x` in a union–find forest `parent` (a root is its own parent),
/// halving the path on the way.
pub fn find_root(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// The mean of `points` (the origin for none).
pub fn centroid(points: &[Point3]) -> Point3 {
    let sum = points.iter().fold(Vec3::zeros(), |s, p| s + p.coords);
    Point3::from(sum / points.len().max(1) as Real)
}

/// True when every component is finite.
#[inline]
pub fn is_finite3(v: &Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_matches_rz_ry_rx() {
        let (r, p, y) = (0.3, -0.7, 1.1);
        let rz = UnitQuat::from_axis_angle(&Vec3::z_axis(), y);
        let ry = UnitQuat::from_axis_angle(&Vec3::y_axis(), p);
        let rx = UnitQuat::from_axis_angle(&Vec3::x_axis(), r);
        let want = rz * ry * rx;
        assert!(rotation_from_rpy(r, p, y).angle_to(&want) < 1e-12);
    }

    #[test]
    fn skew_is_cross_product() {
        let a = Vec3::new(0.1, -2.0, 3.0);
        let b = Vec3::new(4.0, 0.5, -1.0);
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-14);
    }
}
