//! Step 1 of §3.4: the Euclidean projection P → P′ onto the object's surface ∂O,
//! p′ᵢ = argmin_{p ∈ ∂O} ‖p − pᵢ‖₂, through the object's signed distance field.

use super::OptimisationError;
use crate::grasp::Scene;
use crate::math::{Point3, Vec3};

/// A projected contact: the closest surface point and the outward unit normal there (world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// p′ᵢ on ∂O, world frame.
    pub point: Point3,
    /// Outward unit normal of ∂O at p′ᵢ, world frame.
    pub normal: Vec3,
}

/// Projects a placement (world frame, one point per planner finger in contact order) onto the
/// object of `scene`. Non-finite points and a wrong point count are errors.
pub fn project_placement(
    scene: &Scene,
    placement: &[Point3],
) -> Result<Vec<SurfacePoint>, OptimisationError> {
    let expected = scene.model.planner_fingers.len();
    if placement.len() != expected {
        return Err(OptimisationError::ContactCount {
            expected,
            got: placement.len(),
        });
    }
    placement
        .iter()
        .enumerate()
        .map(|(index, p)| {
            if !p.coords.iter().all(|x| x.is_finite()) {
                return Err(OptimisationError::NonFinitePlacement { index });
            }
            let local = scene.body_to_world.inverse_transform_point(p);
            let q = scene.object.sdf.query(&local);
            let point = scene.body_to_world * q.closest;
            let normal = scene.body_to_world.rotation * q.normal;
            if !(point
                .coords
                .iter()
                .chain(normal.iter())
                .all(|x| x.is_finite()))
            {
                return Err(OptimisationError::NonFinitePlacement { index });
            }
            Ok(SurfacePoint { point, normal })
        })
        .collect()
}
