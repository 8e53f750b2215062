//! An object to grasp: its mesh in the body frame, mass, centre of mass and signed distance.
//!
//! Everything downstream (contacts, wrenches, rest poses) works in the body frame, so the mesh
//! is stored already transformed; `mesh_to_body` is kept to map scan-frame data (e.g. point
//! clouds rendered from the original file) the same way.
//!
//! An object can also come from a point cloud alone ([`Object::from_cloud`]): its `mesh` is
//! then a closed mesh of the surface fitted to the points
//! ([`crate::geometry::cloud::reconstruct`]), planned on as any mesh is, with the fitted
//! surface kept in [`Object::fitted`]. When no closed mesh exists, the signed distance is the
//! fitted surface itself and `mesh` holds the cloud's points as vertices without faces, so
//! the collision samples of [`crate::grasp::Scene::new`] and the object radius come from the
//! points.
//!
//! A cloud from one camera ([`Object::from_view`]) becomes the solid of its shadow volume
//! ([`crate::geometry::cloud::shadow`]): the observed surface and the space hidden behind it,
//! a closed mesh the hand must stay out of, with the observed points kept in
//! [`Object::observed`] for the contacts must lie on them.

use super::cache::DerivedCache;
use super::catalogue::{find, CatalogueError};
use super::cloud::reconstruct::reconstruct;
use super::cloud::shadow::{
    check_camera, estimate_camera, shadow_mesh, ObservedView, ShadowConfig,
    OBSERVED_TOLERANCE_SPACINGS,
};
use super::cloud::{
    downsample_to, median_spacing, CloudError, CloudSurface, CloudSurfaceConfig, PointCloud,
    DEFAULT_NORMAL_NEIGHBOURS,
};
use super::mesh::Mesh;
use super::mesh_io::{load_mesh, MeshError};
use super::sdf::ObjectSdf;
use super::sdf_grid::SdfGrid;
use crate::math::{point_from_glam, to_glam, Iso3, Point3, Real};
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

/// Mass given to a user mesh when none is stated: a typical one-hand YCB object (0.1–0.6 kg).
pub const DEFAULT_MASS: Real = 0.3;

/// Density given to a cloud object without a stated mass, kg/m³, applied to the volume of the
/// convex hull of its points and their shadows on the table.
pub const DEFAULT_CLOUD_DENSITY: Real = 500.0;

/// Most points of a downsampled cloud used for its mass estimate (the shadow hull).
const HULL_POINTS: usize = 20_000;

/// Why an object could not be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ObjectError {
    /// Its mesh could not be loaded or failed validation.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// Its catalogue name is unknown.
    #[error(transparent)]
    Catalogue(#[from] CatalogueError),
    /// Its point cloud is unusable.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// The mass is zero, negative or not finite.
    #[error("object `{name}`: invalid mass {mass} kg; give a positive mass such as --mass 0.3")]
    InvalidMass {
        /// The object.
        name: String,
        /// The mass given.
        mass: Real,
    },
}

/// An object to grasp, everything in its body frame.
pub struct Object {
    /// The object's name: the catalogue name or the file stem.
    pub name: String,
    /// Surface mesh in the body frame.
    pub mesh: Mesh,
    /// Mesh (file) frame → body frame.
    pub mesh_to_body: Iso3,
    /// Mass in kg.
    pub mass: Real,
    /// Centre of mass in the body frame, at uniform density.
    pub com: Point3,
    /// Signed distance to `mesh`.
    pub sdf: ObjectSdf,
    /// For a single camera view ([`Object::from_view`]): the camera and the points it saw,
    /// the only surface contacts may lie on. `None` for a mesh or a complete cloud.
    pub observed: Option<ObservedView>,
    /// For a complete cloud planned on a closed mesh of its fitted surface
    /// ([`Object::from_cloud`]): that surface. `None` otherwise.
    pub fitted: Option<Arc<CloudSurface>>,
    /// Body-frame structures built from `mesh` and `sdf` on first use and shared by every
    /// scene of this object (each rest pose, each planning run).
    pub(crate) derived: Derived,
}

/// Body-frame structures of an [`Object`] that do not depend on where it stands: building
/// them takes longer than the rest of a scene (the solvers' grid samples the exact field at
/// about 10⁶ nodes), so rest poses of one object share them.
#[derive(Debug, Default)]
pub(crate) struct Derived {
    /// The clearance tests' surface samples ([`crate::grasp::Scene::new`]).
    pub(crate) surface_samples: OnceLock<Arc<Vec<Point3>>>,
    /// The solvers' signed-distance grid: `None` until built, then `Some(None)` when it
    /// cannot be built ([`crate::grasp::Scene::solver_object_collider`]). A lock rather than
    /// a `OnceLock` so that [`Object::release_solver_grid`] can drop it.
    pub(crate) solver_grid: Mutex<Option<Option<Arc<SdfGrid>>>>,
    /// Whether the mesh has no boundary ([`crate::geometry::topology::is_boundary_free`]), so
    /// that its signed distance is 1-Lipschitz everywhere.
    pub(crate) boundary_free: OnceLock<bool>,
    /// Where the solvers' grid and the surface samples are kept between runs
    /// ([`Object::with_derived_cache`]); `None`: built every time.
    pub(crate) cache: Option<Arc<DerivedCache>>,
}

impl Derived {
    /// The solvers' grid, built by `build` on first use (under the lock, so once).
    pub(crate) fn solver_grid(
        &self,
        build: impl FnOnce() -> Option<Arc<SdfGrid>>,
    ) -> Option<Arc<SdfGrid>> {
        let mut slot = self
            .solver_grid
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        slot.get_or_insert_with(build).clone()
    }
}

impl std::fmt::Debug for Object {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Object")
            .field("name", &self.name)
            .field("mesh", &self.mesh.source)
            .field("vertices", &self.mesh.vertices.len())
            .field("faces", &self.mesh.faces.len())
            .field("mass", &self.mass)
            .field("com", &self.com)
            .finish_non_exhaustive()
    }
}

impl Object {
    /// Builds an object from a mesh already in the body frame. The mass is taken as given;
    /// the centre of mass is the mesh's uniform-density centroid.
    pub fn from_mesh(
        name: impl Into<String>,
        mesh_body: Mesh,
        mesh_to_body: Iso3,
        mass: Real,
    ) -> Object {
        let com = mesh_body.center_of_mass();
        let sdf = ObjectSdf::new(&mesh_body);
        Object {
            name: name.into(),
            mesh: mesh_body,
            mesh_to_body,
            mass,
            com,
            sdf,
            observed: None,
            fitted: None,
            derived: Derived::default(),
        }
    }

    /// A catalogue object: the real scan from `ycb_dir` when given, else the built-in shape of
    /// true dimensions (no files needed). Mass and body frame come from the catalogue.
    pub fn from_catalogue(name: &str, ycb_dir: Option<&Path>) -> Result<Object, ObjectError> {
        let entry = find(name)?;
        let mesh = match ycb_dir {
            Some(dir) => entry.load_scan(dir)?,
            None => entry.builtin_mesh(),
        };
        Ok(Object::from_mesh(
            entry.name,
            mesh,
            entry.mesh_to_body,
            entry.mass,
        ))
    }

    /// A user mesh file (see [`load_mesh`] for formats and `scale`), its file frame taken as
    /// the body frame. `mass` defaults to [`DEFAULT_MASS`].
    pub fn from_file(path: &Path, scale: Real, mass: Option<Real>) -> Result<Object, ObjectError> {
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        let mass = mass.unwrap_or(DEFAULT_MASS);
        if !(mass.is_finite() && mass > 0.0) {
            return Err(ObjectError::InvalidMass { name, mass });
        }
        let mesh = load_mesh(path, scale)?;
        Ok(Object::from_mesh(name, mesh, Iso3::identity(), mass))
    }

    /// The surface fitted to the object's point cloud when it came from a complete one
    /// (planned on its closed mesh or on the surface itself); `None` for a mesh or a view.
    pub fn cloud_surface(&self) -> Option<&CloudSurface> {
        self.fitted.as_deref().or_else(|| self.sdf.cloud())
    }

    /// Drops the solvers' signed-distance grid (a few MB), for a caller done with every scene
    /// of this object, e.g. `gen_dataset` after the object's last unit. A later scene builds
    /// it again, with the same values.
    pub fn release_solver_grid(&self) {
        *self
            .derived
            .solver_grid
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = None;
    }

    /// The same object, keeping what its scenes derive from the mesh alone (the solvers'
    /// grid and the clearance tests' surface samples) in `cache` and reading it back from
    /// there on later runs ([`crate::geometry::cache`]). Only an object whose signed distance
    /// is its mesh's is stored; a cloud's fitted surface is built every time.
    pub fn with_derived_cache(mut self, cache: Arc<DerivedCache>) -> Self {
        self.derived.cache = Some(cache);
        self
    }

    /// The store given to [`Object::with_derived_cache`], when it applies to this object.
    pub fn derived_cache(&self) -> Option<&DerivedCache> {
        self.derived
            .cache
            .as_deref()
            .filter(|_| self.sdf.mesh().is_some() && !self.mesh.faces.is_empty())
    }
}

impl Object {
    /// An object seen only as a point cloud in the world frame, table at z = 0 (see
    /// [`crate::geometry::cloud`]). The body frame is the world frame (`mesh_to_body` is the
    /// identity; place it with `Iso3::identity()`). Points within
    /// [`crate::geometry::cloud::TABLE_CLEARANCE`] of the table or under it are dropped first, as
    /// [`crate::geometry::cloud::load_cloud`] drops them.
    ///
    /// Normals are estimated when the cloud has none ([`PointCloud::with_normals`], 16
    /// neighbours). With `config.closed_mesh` (the default) the object is the closed mesh of
    /// the fitted surface ([`reconstruct`]); when that fails (a cloud open on a side), a
    /// warning says so and the signed distance is the fitted surface itself, far slower to
    /// plan on. The mass is `mass`, else [`DEFAULT_CLOUD_DENSITY`] × the volume `V` of
    /// the convex hull `H` of the points and their projections onto the table (a camera sees
    /// the top and sides; the object stands on its shadow). The centre of mass is `H`'s
    /// uniform-density centroid.
    pub fn from_cloud(
        name: impl Into<String>,
        cloud: PointCloud,
        mass: Option<Real>,
        config: CloudSurfaceConfig,
    ) -> Result<Object, ObjectError> {
        let name = name.into();
        let (cloud, cell) = prepare(cloud, &config)?;
        let surface = CloudSurface::new(&cloud, config)?;
        let (mass, com) = mass_and_com(&name, &cloud, cell, mass)?;
        let closed = config
            .closed_mesh
            .then(|| reconstruct(&surface, &cloud.source))
            .and_then(|r| {
                r.map_err(|e| tracing::warn!("{e}; planning on the fitted surface itself (slower)"))
                    .ok()
            });
        let (mesh, sdf, fitted) = match closed {
            Some(mesh) => {
                tracing::info!(
                    "{}: planning on a closed mesh of the surface fitted to its {} points ({} triangles)",
                    cloud.source,
                    cloud.points.len(),
                    mesh.faces.len()
                );
                let sdf = ObjectSdf::new(&mesh);
                (mesh, sdf, Some(Arc::new(surface)))
            }
            None => (
                Mesh::new(cloud.source.clone(), cloud.points, Vec::new()),
                ObjectSdf::from_cloud(surface),
                None,
            ),
        };
        Ok(Object {
            name,
            mesh,
            mesh_to_body: Iso3::identity(),
            mass,
            com,
            sdf,
            observed: None,
            fitted,
            derived: Derived::default(),
        })
    }

    /// A point cloud that may be one camera view: with `camera` given (world frame), or when
    /// the camera estimated from the normals ([`estimate_camera`]) sees at least
    /// [`crate::geometry::cloud::shadow::SINGLE_VIEW_FACING`] of them facing it, the object is
    /// the view's shadow volume ([`shadow_mesh`] with `shadow`): its mesh, signed distance and
    /// the solvers' grid are the closed solid of the observed surface and the space hidden
    /// behind it, and [`Object::observed`] keeps the observed points (normals turned to face
    /// the camera) with a contact tolerance of [`OBSERVED_TOLERANCE_SPACINGS`] median
    /// spacings. Otherwise (normals facing every way: a complete or fused cloud) it is
    /// [`Object::from_cloud`], with a log line saying so. Mass and centre of mass are
    /// [`Object::from_cloud`]'s.
    ///
    /// Errors: those of [`Object::from_cloud`], and a camera that is not finite, not above the
    /// table or does not see the cloud ([`check_camera`]).
    pub fn from_view(
        name: impl Into<String>,
        cloud: PointCloud,
        camera: Option<Point3>,
        mass: Option<Real>,
        config: CloudSurfaceConfig,
        shadow: &ShadowConfig,
    ) -> Result<Object, ObjectError> {
        let name = name.into();
        if let Some(eye) = &camera {
            check_camera(eye, &cloud.points, "--camera")?;
        }
        let estimated = cloud.normals.is_none();
        let (mut cloud, cell) = prepare(cloud, &config)?;
        let normals = cloud.normals.clone().unwrap_or_default();
        let eye = match camera {
            Some(eye) => eye,
            None => match estimate_camera(&cloud.points, &normals) {
                Some(est) if est.is_single_view() => {
                    tracing::info!(
                        "{}: one camera view ({:.0} % of the normals face the estimated camera at ({:.3}, {:.3}, {:.3}) m); the hidden space behind it is kept free of the hand (--camera to give it)",
                        cloud.source,
                        100.0 * est.facing,
                        est.eye.x,
                        est.eye.y,
                        est.eye.z
                    );
                    est.eye
                }
                est => {
                    tracing::info!(
                        "{}: not one camera view (only {:.0} % of the normals face one camera); planning on the whole cloud's surface (--camera forces single-view treatment)",
                        cloud.source,
                        100.0 * est.map_or(0.0, |e| e.facing)
                    );
                    return Object::from_cloud(name, cloud, mass, config);
                }
            },
        };
        check_camera(&eye, &cloud.points, "--camera")?;
        if let Some(n) = &mut cloud.normals {
            for (p, n) in cloud.points.iter().zip(n.iter_mut()) {
                if n.dot(&(eye - p)) < 0.0 {
                    *n = -*n;
                }
            }
        }
        let surface = CloudSurface::new(&cloud, config)?;
        let mesh = shadow_mesh(&cloud.points, &eye, Some(&surface), shadow, &cloud.source)?;
        let (mass, com) = mass_and_com(&name, &cloud, cell, mass)?;
        let tolerance = OBSERVED_TOLERANCE_SPACINGS * median_spacing(&cloud.points);
        let normals = cloud.normals.clone().unwrap_or_default();
        let observed =
            ObservedView::new(eye, cloud.points, normals, tolerance).ok_or_else(|| {
                CloudError::BadParameter(format!("{}: no finite observed points", cloud.source))
            })?;
        let observed = if estimated {
            observed.with_estimated_normals()
        } else {
            observed
        };
        let sdf = ObjectSdf::new(&mesh);
        Ok(Object {
            name,
            mesh,
            mesh_to_body: Iso3::identity(),
            mass,
            com,
            sdf,
            observed: Some(observed),
            fitted: None,
            derived: Derived::default(),
        })
    }
}

/// The cloud without its points on or under the table ([`PointCloud::drop_table_points`], as
/// [`crate::geometry::cloud::load_cloud`] drops them: a camera cannot tell them from the table,
/// and a cloud built in memory must plan as the same cloud read from a file does), thinned to
/// `config.max_points` (with a log line) and with normals, and the voxel size used when it
/// was thinned.
fn prepare(
    mut cloud: PointCloud,
    config: &CloudSurfaceConfig,
) -> Result<(PointCloud, Option<Real>), CloudError> {
    cloud.drop_table_points()?;
    let before = cloud.points.len();
    let (cloud, cell) = downsample_to(cloud, config.max_points)?;
    if let Some(cell) = cell {
        tracing::warn!(
                "{}: {before} points are over the limit of {}; voxel-downsampled ({:.2} mm voxels) to {} points",
                cloud.source,
                config.max_points,
                1e3 * cell,
                cloud.points.len()
            );
    }
    Ok((cloud.with_normals(DEFAULT_NORMAL_NEIGHBOURS)?, cell))
}

/// `mass` (else [`DEFAULT_CLOUD_DENSITY`] × the shadow hull's volume) and the hull's centroid.
fn mass_and_com(
    name: &str,
    cloud: &PointCloud,
    cell: Option<Real>,
    mass: Option<Real>,
) -> Result<(Real, Point3), ObjectError> {
    // A thinned cloud's hull (for the mass only) comes from a coarser copy: parry's hull of
    // 2 × 200,000 points takes seconds, and the volume changes by about a voxel's depth.
    let hull = match cell {
        Some(_) => shadow_hull(&downsample_to(cloud.clone(), HULL_POINTS)?.0)?,
        None => shadow_hull(cloud)?,
    };
    let mass = mass.unwrap_or(DEFAULT_CLOUD_DENSITY * hull.volume());
    if !(mass.is_finite() && mass > 0.0) {
        return Err(ObjectError::InvalidMass {
            name: name.to_string(),
            mass,
        });
    }
    Ok((mass, hull.center_of_mass()))
}

/// The convex hull of a cloud's points and their projections onto z = 0, as a mesh.
fn shadow_hull(cloud: &PointCloud) -> Result<Mesh, CloudError> {
    let pts: Vec<_> = cloud
        .points
        .iter()
        .flat_map(|p| [to_glam(p), to_glam(&Point3::new(p.x, p.y, 0.0))])
        .collect();
    let (verts, tris) = parry3d_f64::transformation::try_convex_hull(&pts).map_err(|e| {
        CloudError::BadParameter(format!(
            "{}: no convex hull for the mass estimate ({e:?}); give --mass, or a cloud that is not flat",
            cloud.source
        ))
    })?;
    Ok(Mesh::new(
        format!("hull of {}", cloud.source),
        verts.into_iter().map(point_from_glam).collect(),
        tris,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_cracker_box_has_catalogue_mass_and_central_com() {
        let o = Object::from_catalogue("003_cracker_box", None).unwrap();
        assert_eq!(o.mass, 0.411);
        assert_eq!(o.mesh.source, "builtin:003_cracker_box");
        assert!(o.com.coords.norm() < 1e-12, "{:?}", o.com);
        assert!((o.mesh.volume() - 0.159 * 0.2084 * 0.0668).abs() < 1e-9);
    }

    #[test]
    fn bad_mass_and_unknown_name_are_errors() {
        let e = Object::from_file(Path::new("x.obj"), 1.0, Some(-1.0)).unwrap_err();
        assert!(matches!(e, ObjectError::InvalidMass { .. }), "{e}");
        let e = Object::from_catalogue("nope", None).unwrap_err();
        assert!(matches!(e, ObjectError::Catalogue(_)), "{e}");
    }
}
