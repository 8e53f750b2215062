//! Contacts of fingertip spheres on an object, and how the contact point and normal move with
//! the tip centre (the chain from ∇_contacts J to ∇_q J, issue 3).
//!
//! # Math
//!
//! A fingertip is a sphere of centre `K(q)` and radius `r`. Its contact with the object is
//! the closest surface point `p = c(K)` with the outward normal `n̂(K)` there; the sphere
//! touches when `d(K) = r`, and `K = p + d n̂`. This differs from the paper, which takes the
//! contact at the tip centre (see the QP's docs).
//!
//! [`PatchField`] gives the same contact with the normal averaged over the pad's contact
//! patch, the one the certificate checks, for the lower level's J.
//!
//! The derivatives are analytic, from the **local geometry** of the closest feature (not finite
//! differences): [`ObjectSdf::query_with_jacobian`] for meshes (face `I − n̂n̂ᵀ`, 0; edge
//! `êêᵀ`, `(I − êêᵀ − n̂n̂ᵀ)/d`; vertex 0, `(I − n̂n̂ᵀ)/d`), closed forms for the analytic
//! fields. For the object at pose `T = (R, t)` (body to world) and a world tip centre `K`:
//!
//! ```text
//!   p = T c(T⁻¹K),   n̂ = R n̂_b(T⁻¹K),   ∂p/∂K = R (∂c/∂x) Rᵀ,   ∂n̂/∂K = R (∂n̂_b/∂x) Rᵀ
//! ```
//!
//! and through the hand's point Jacobian `J_K = ∂K/∂δ` ([`crate::hand::Kinematics`]),
//! `∂p/∂δ = (∂p/∂K) J_K` and `∂n̂/∂δ = (∂n̂/∂K) J_K` ([`TipContact::chain`]).

use super::Contact;
use crate::geometry::field::SdfQuery;
use crate::geometry::field::{HalfSpaceField, SignedDistanceField, SphereField};
use crate::geometry::patch::{patch_normal, PatchConfig};
use crate::geometry::sdf::ObjectSdf;
use crate::math::{Iso3, Mat3, Point3, Real};
use nalgebra::Matrix3xX;

/// A signed distance field that also gives ∂closest/∂p and ∂normal/∂p.
pub trait ContactField: SignedDistanceField {
    /// The query at `p` with ∂closest/∂p and ∂normal/∂p (body frame).
    fn query_with_jacobians(&self, p: &Point3) -> (SdfQuery, Mat3, Mat3);
}

impl ContactField for ObjectSdf {
    fn query_with_jacobians(&self, p: &Point3) -> (SdfQuery, Mat3, Mat3) {
        let j = self.query_with_jacobian(p);
        (j.query, j.dclosest, j.dnormal)
    }
}

/// An object's surface seen through the pad: the contact normal is the mean over the pad's
/// patch ([`patch_normal`], radius [`PatchConfig::default`]), the normal the certificate
/// balances forces on; distance and closest point are the field's.
///
/// ∂n̂/∂p stays the closest feature's (zero on a face). The exact derivative of the patch
/// normal, by central differences, was tried: J's gradient then matched finite differences,
/// but MuJoCo held fewer of the grasps found (16 of 20 YCB grasps, against 22 of 26 and 36 of
/// 37 in runs without it) at four more patch queries per contact and evaluation.
pub struct PatchField<'a>(pub &'a ObjectSdf);

impl PatchField<'_> {
    /// `q` with its normal replaced by the patch normal at its closest point, if there is one.
    fn with_patch_normal(&self, mut q: SdfQuery) -> SdfQuery {
        if let Ok(patch) = patch_normal(self.0, &q.closest, PatchConfig::default().radius) {
            q.normal = patch.normal;
        }
        q
    }
}

impl SignedDistanceField for PatchField<'_> {
    fn query(&self, p: &Point3) -> SdfQuery {
        self.with_patch_normal(SignedDistanceField::query(self.0, p))
    }
}

impl ContactField for PatchField<'_> {
    fn query_with_jacobians(&self, p: &Point3) -> (SdfQuery, Mat3, Mat3) {
        let (q, dc, dn) = self.0.query_with_jacobians(p);
        (self.with_patch_normal(q), dc, dn)
    }
}

impl ContactField for SphereField {
    /// With `ρ = |p − centre|`: `∂c/∂p = r (I − n̂n̂ᵀ)/ρ`, `∂n̂/∂p = (I − n̂n̂ᵀ)/ρ`; zero at the
    /// centre, where the normal is undefined.
    fn query_with_jacobians(&self, p: &Point3) -> (SdfQuery, Mat3, Mat3) {
        let q = SignedDistanceField::query(self, p);
        let rho = (p - self.center).norm();
        if rho == 0.0 {
            return (q, Mat3::zeros(), Mat3::zeros());
        }
        let proj = (Mat3::identity() - q.normal * q.normal.transpose()) / rho;
        (q, proj * self.radius, proj)
    }
}

impl ContactField for HalfSpaceField {
    /// `∂c/∂p = I − n̂n̂ᵀ`, `∂n̂/∂p = 0`.
    fn query_with_jacobians(&self, p: &Point3) -> (SdfQuery, Mat3, Mat3) {
        let q = SignedDistanceField::query(self, p);
        let n = self.normal;
        (q, Mat3::identity() - n * n.transpose(), Mat3::zeros())
    }
}

/// A fingertip's contact on the object and its derivatives, world frame.
#[derive(Clone, Copy, Debug)]
pub struct TipContact {
    /// The closest surface point and the outward normal there.
    pub contact: Contact,
    /// The tip centre K.
    pub tip_center: Point3,
    /// Signed distance of the tip centre, positive outside; the sphere's gap is this minus its
    /// radius.
    pub signed_distance: Real,
    /// ∂p/∂K.
    pub dpoint_dtip: Mat3,
    /// ∂n̂/∂K.
    pub dnormal_dtip: Mat3,
}

impl TipContact {
    /// `(∂p/∂δ, ∂n̂/∂δ) = (∂p/∂K · J, ∂n̂/∂K · J)` for the tip centre's Jacobian `J = ∂K/∂δ`
    /// (3 × (6+n), [`crate::hand::Kinematics::point_jacobian`]).
    pub fn chain(&self, tip_jacobian: &Matrix3xX<Real>) -> (Matrix3xX<Real>, Matrix3xX<Real>) {
        (
            self.dpoint_dtip * tip_jacobian,
            self.dnormal_dtip * tip_jacobian,
        )
    }
}

/// The contact of a tip centred at `tip_center_world` on the object whose body frame is at
/// `body_to_world` (module docs). A non-finite tip centre gives NaN fields; never panics.
pub fn tip_contact<F: ContactField + ?Sized>(
    field: &F,
    body_to_world: &Iso3,
    tip_center_world: &Point3,
) -> TipContact {
    let local = body_to_world.inverse_transform_point(tip_center_world);
    let (q, dc, dn) = field.query_with_jacobians(&local);
    let r = body_to_world.rotation.to_rotation_matrix();
    let (r, rt) = (*r.matrix(), r.matrix().transpose());
    TipContact {
        contact: Contact {
            point: body_to_world * q.closest,
            normal: body_to_world.rotation * q.normal,
        },
        tip_center: *tip_center_world,
        signed_distance: q.distance,
        dpoint_dtip: r * dc * rt,
        dnormal_dtip: r * dn * rt,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{UnitQuat, Vec3};

    #[test]
    fn sphere_field_contact_in_world_frame() {
        let ball = SphereField {
            center: Point3::origin(),
            radius: 0.05,
        };
        let pose = Iso3::from_parts(
            Vec3::new(1.0, 2.0, 3.0).into(),
            UnitQuat::from_scaled_axis(Vec3::new(0.3, 0.2, -0.5)),
        );
        let tip = pose * Point3::new(0.08, 0.0, 0.0);
        let c = tip_contact(&ball, &pose, &tip);
        assert!((c.signed_distance - 0.03).abs() < 1e-12);
        let want_n = pose.rotation * Vec3::x();
        assert!((c.contact.normal - want_n).norm() < 1e-12);
        assert!((c.contact.point - pose * Point3::new(0.05, 0.0, 0.0)).norm() < 1e-12);
        // Moving K along the normal moves nothing; across it, p moves by r/ρ.
        assert!((c.dpoint_dtip * want_n).norm() < 1e-12);
        let t = pose.rotation * Vec3::y();
        assert!((c.dpoint_dtip * t - t * (0.05 / 0.08)).norm() < 1e-12);
        assert!((c.dnormal_dtip * t - t / 0.08).norm() < 1e-12);
    }

    #[test]
    fn nan_tip_does_not_panic() {
        let plane = HalfSpaceField {
            normal: Vec3::z(),
            offset: 0.0,
        };
        let c = tip_contact(&plane, &Iso3::identity(), &Point3::new(Real::NAN, 0.0, 0.0));
        assert!(c.signed_distance.is_nan() || c.contact.point.x.is_nan());
    }
}
