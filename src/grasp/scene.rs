//! Everything a grasp is planned and certified against: the hand, the object placed in the
//! world, the table top z = 0, and the precomputed collision structures.

use crate::geometry::field::SignedDistanceField;
use crate::geometry::object::Object;
use crate::geometry::sample::sample_poisson_disk;
use crate::geometry::sdf_grid::SdfGrid;
use crate::geometry::topology::is_boundary_free;
use crate::hand::collision::{ClearanceConfig, HandCollider, ObjectCollider};
use crate::hand::self_collision::SelfCollision;
use crate::hand::HandModel;
use crate::math::{Iso3, Point3, Real};
use std::sync::{Arc, OnceLock};

/// Spacing of the object-surface samples used by the box clearance test, metres.
pub const SURFACE_SAMPLE_SPACING: Real = 0.0015;

/// Node spacing of the solvers' signed-distance grid, metres (trilinear error ≈ h²κ/8).
pub const SOLVER_GRID_SPACING: Real = 0.0015;

/// Padding of the solvers' grid around the object's bounding box, metres: beyond it every
/// point is farther than any clearance the solvers refine.
pub const SOLVER_GRID_PAD: Real = 0.012;

/// The solvers' object-surface samples are thinned to one per cube of this side, metres.
pub const SOLVER_SAMPLE_SPACING: Real = 0.0025;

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
    /// The hand's self-collision pairs.
    pub self_collision: SelfCollision,
    /// A characteristic length of the object (its bounding radius about the centre of mass),
    /// metres: the torque scale L of the wrench QP.
    pub object_radius: Real,
    /// The solvers' object collider (same samples, the field through an [`SdfGrid`]), built
    /// on first use by [`Scene::solver_object_collider`].
    solver_object: OnceLock<ObjectCollider<'a>>,
    /// The solvers' grid, held from first use ([`Scene::solver_grid`]).
    solver_grid: OnceLock<Option<Arc<SdfGrid>>>,
    /// The screened exact collider, built on first use by [`Scene::exact_object_collider`];
    /// `None` when the object cannot be screened.
    screened_object: OnceLock<Option<ObjectCollider<'a>>>,
}

impl<'a> Scene<'a> {
    /// Builds the scene. Surface samples for the clearance test are the mesh vertices plus a
    /// Poisson-disk set at [`SURFACE_SAMPLE_SPACING`] (deterministic; read back from the
    /// object's store when it has one, [`Object::with_derived_cache`]).
    pub fn new(model: &'a HandModel, object: &'a Object, body_to_world: Iso3) -> Self {
        // Body frame, so built once per object and shared by its rest poses.
        let samples = object.derived.surface_samples.get_or_init(|| {
            let poisson = || {
                sample_poisson_disk(&object.mesh, SURFACE_SAMPLE_SPACING, None, 0)
                    .map(|extra| extra.iter().map(|s| s.point).collect())
                    .unwrap_or_default()
            };
            let extra = match object.derived_cache() {
                Some(cache) => cache.surface_samples(
                    &object.mesh,
                    &object.sdf,
                    SURFACE_SAMPLE_SPACING,
                    0,
                    poisson,
                ),
                None => poisson(),
            };
            let mut samples = object.mesh.vertices.clone();
            samples.extend(extra);
            Arc::new(samples)
        });
        let object_radius = object
            .mesh
            .vertices
            .iter()
            .map(|v| (v - object.com).norm())
            .fold(0.0, Real::max);
        let collider = HandCollider::new(model, ClearanceConfig::default());
        let trimesh = object.sdf.mesh().and_then(|m| m.trimesh());
        Self {
            model,
            object,
            body_to_world,
            com_world: body_to_world * object.com,
            self_collision: SelfCollision::new(model, &collider),
            collider,
            object_collider: ObjectCollider::new(&object.sdf, body_to_world, samples)
                .with_mesh(trimesh),
            object_radius,
            solver_object: OnceLock::new(),
            solver_grid: OnceLock::new(),
            screened_object: OnceLock::new(),
        }
    }

    /// The object collider for the optimisers' inner loop: the object's surface samples with
    /// samples thinned to [`SOLVER_SAMPLE_SPACING`] and its field sampled once on an [`SdfGrid`] (body frame, [`SOLVER_GRID_SPACING`],
    /// [`SOLVER_GRID_PAD`]), about 100× cheaper per query than the exact field. Certification
    /// uses it only for the approach's far field ([`crate::grasp::approach`]), and measures
    /// every shape it puts near the surface again exactly. Falls back to the exact field when the grid cannot be built, and for an
    /// object known only as a point cloud.
    pub fn solver_object_collider(&self) -> &ObjectCollider<'a> {
        self.solver_object.get_or_init(|| {
            let thinned = self.object_collider.thinned(SOLVER_SAMPLE_SPACING);
            match self.solver_grid() {
                Some(g) => thinned.with_field(Arc::clone(g) as Arc<dyn SignedDistanceField>),
                None => thinned,
            }
        })
    }

    /// The solvers' grid of this scene's object, built on first use and then held by the
    /// scene (so that [`crate::geometry::object::Object::release_solver_grid`] never takes it
    /// from a scene in use), or read back from the object's store when it has one
    /// ([`Object::with_derived_cache`]); `None` when it cannot be built.
    fn solver_grid(&self) -> Option<&Arc<SdfGrid>> {
        self.solver_grid
            .get_or_init(|| {
                // Body frame, so built once per object and shared by its rest poses. A cloud
                // surface (no faces) is only defined near its points; sampled on a grid far
                // from them it misleads the solvers, so they query it exactly.
                let object = self.object;
                object.derived.solver_grid(|| {
                    let mesh = &object.mesh;
                    (!mesh.faces.is_empty())
                        .then(|| mesh.aabb())
                        .flatten()
                        .and_then(|(lo, hi)| {
                            let build = || {
                                SdfGrid::build(
                                    &object.sdf,
                                    lo,
                                    hi,
                                    SOLVER_GRID_PAD,
                                    SOLVER_GRID_SPACING,
                                )
                                .map_err(|e| {
                                    tracing::warn!(
                                        "solver grid not built, using the exact field: {e}"
                                    )
                                })
                                .ok()
                            };
                            match object.derived_cache() {
                                Some(cache) => cache.grid(
                                    mesh,
                                    &object.sdf,
                                    SOLVER_GRID_PAD,
                                    SOLVER_GRID_SPACING,
                                    build,
                                ),
                                None => build(),
                            }
                        })
                        .map(Arc::new)
                })
            })
            .as_ref()
    }

    /// Builds now what the solvers and the certificate otherwise build on first use: the
    /// solvers' collider with its grid ([`Scene::solver_object_collider`]) and the
    /// certificate's screened exact collider with the mesh's boundary test
    /// ([`Scene::exact_object_collider`]; 6.6 ms on the cracker box scan, which the first
    /// certified sample of a run paid before). A set-up is then timed apart from the samples.
    pub fn prepare(&self) {
        let _ = self.solver_object_collider();
        let _ = self.exact_object_collider();
    }

    /// The exact object collider, screened by the solvers' grid of its field
    /// ([`ObjectCollider::with_screen`]: the same answers below the margin, far fewer exact
    /// queries) when the mesh has no boundary ([`is_boundary_free`]), so that its signed
    /// distance is 1-Lipschitz as the screen's bound requires; otherwise, or without a grid
    /// (a cloud), the exact collider itself. The grid is built here if the solvers have not
    /// built it yet, so that a certificate never depends on what ran before it.
    pub fn exact_object_collider(&self) -> &ObjectCollider<'a> {
        self.screened_object
            .get_or_init(|| {
                let object = self.object;
                let boundary_free = *object
                    .derived
                    .boundary_free
                    .get_or_init(|| object.sdf.mesh().is_some() && is_boundary_free(&object.mesh));
                boundary_free
                    .then(|| self.solver_grid())
                    .flatten()
                    .map(|g| self.object_collider.with_screen(Arc::clone(g)))
            })
            .as_ref()
            .unwrap_or(&self.object_collider)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    /// The solvers' grid of an object outlives its scenes until released; built again after
    /// [`Object::release_solver_grid`], it answers exactly as before.
    #[test]
    fn released_solver_grid_is_rebuilt_with_the_same_values() {
        let model = HandModel::allegro_right();
        let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
        let pose = Iso3::translation(0.0, 0.0, 0.05);
        let probes: Vec<Point3> = (0..20)
            .map(|k| {
                let t = k as Real * 0.37;
                Point3::new(0.05 * t.cos(), 0.05 * t.sin(), 0.01 + 0.004 * k as Real)
            })
            .collect();
        let answers = |scene: &Scene| -> Vec<(Real, Vec3)> {
            let c = scene.solver_object_collider();
            probes
                .iter()
                .map(|p| {
                    let (d, _, n) = c.query_world(p);
                    (d, n)
                })
                .collect()
        };
        let first = answers(&Scene::new(&model, &object, pose));
        let held = object
            .derived
            .solver_grid(|| unreachable!("the grid is held"));
        assert!(held.is_some(), "a mesh object has a solver grid");
        drop(held);
        object.release_solver_grid();
        assert!(object.derived.solver_grid.lock().unwrap().is_none());
        let again = answers(&Scene::new(&model, &object, pose));
        assert_eq!(first, again);
    }
}
