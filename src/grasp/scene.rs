//! Everything a grasp is planned and certified against: the hand, the object placed in the
//! world, the table top z = 0, and the precomputed collision structures.

use crate::geometry::object::Object;
use crate::geometry::sample::sample_poisson_disk;
use crate::hand::collision::{ClearanceConfig, HandCollider, ObjectCollider};
use crate::hand::HandModel;
use crate::math::{Iso3, Point3, Real};

/// Spacing of the object-surface samples used by the box clearance test, metres.
pub const SURFACE_SAMPLE_SPACING: Real = 0.0015;

/// A hand, an object placed in the world and the table, ready for queries.
pub struct Scene<'a> {
    /// The hand model.
    pub model: &'a HandModel,
    /// The object (body-frame mesh, mass, centre of mass, signed distance).
    pub object: &'a Object,
    /// Body frame → world.
    pub body_to_world: Iso3,
    /// Centre of mass in the world.
    pub com_world: Point3,
    /// The hand's collision shapes and clearance tests.
    pub collider: HandCollider,
    /// The object for the clearance tests.
    pub object_collider: ObjectCollider<'a>,
    /// A characteristic length of the object (its bounding radius about the centre of mass),
    /// metres: the torque scale L of the wrench QP.
    pub object_radius: Real,
}

impl<'a> Scene<'a> {
    /// Builds the scene. Surface samples for the clearance test are the mesh vertices plus a
    /// Poisson-disk set at [`SURFACE_SAMPLE_SPACING`] (deterministic).
    pub fn new(model: &'a HandModel, object: &'a Object, body_to_world: Iso3) -> Self {
        let mut samples = object.mesh.vertices.clone();
        if let Ok(extra) = sample_poisson_disk(&object.mesh, SURFACE_SAMPLE_SPACING, None, 0) {
            samples.extend(extra.iter().map(|s| s.point));
        }
        let object_radius = object
            .mesh
            .vertices
            .iter()
            .map(|v| (v - object.com).norm())
            .fold(0.0, Real::max);
        Self {
            model,
            object,
            body_to_world,
            com_world: body_to_world * object.com,
            collider: HandCollider::new(model, ClearanceConfig::default()),
            object_collider: ObjectCollider::new(&object.sdf, body_to_world, &samples),
            object_radius,
        }
    }
}
