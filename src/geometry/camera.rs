//! Virtual depth cameras: the cloud a camera sees of an object standing on the table.
//!
//! One renderer serves the dataset generator and `infer`, so the clouds the network trains on
//! and the clouds it is given are made the same way.
//!
//! # Math
//! A pinhole camera of `width × height` pixels and vertical field of view φ has focal length
//! f = (height/2) / tan(φ/2) pixels and principal point (c_x, c_y) = (width/2, height/2). Its
//! frame is OpenCV's: +z along the optical axis, +x to the right of the image, +y down. The
//! ray of pixel (u, v) (centres at u + ½, v + ½) has direction
//!
//! ```text
//!   d = R · normalize((u + ½ − c_x)/f, (v + ½ − c_y)/f, 1)      (R: camera to world)
//! ```
//!
//! from the camera centre o. Its first hit on the object's mesh at time t (parry's BVH ray
//! cast) is kept unless the table plane z = 0 is hit first. Depth noise is Gaussian along the
//! optical axis: the measured depth is z = t·(d·ẑ_cam) + σ·ξ with ξ ~ N(0, 1), so the point
//! is o + d·z/(d·ẑ_cam). The normal is the hit triangle's, turned to face the camera.
//!
//! Cameras for a view set look at the object's centre from azimuths spread around it
//! (view k of V at 2π(k + u_k)/V, u_k ~ U[0, 1)), elevations uniform in `elevation` and
//! distances uniform in `distance`, all drawn from the seed.

use crate::geometry::object::Object;
use crate::geometry::sample::{sample_poisson_count, SampleError};
use crate::math::{to_glam, vec_from_glam, vec_to_glam, Iso3, Point3, Real, UnitQuat, Vec3};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::TriMesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A pinhole depth camera's image and noise.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraIntrinsics {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Vertical field of view, radians.
    pub fov_y: Real,
    /// Standard deviation of the depth noise, metres.
    pub depth_noise: Real,
}

impl Default for CameraIntrinsics {
    /// 640 × 480 pixels, 45° vertical field of view (a RealSense D435-like depth image),
    /// 0.5 mm depth noise.
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fov_y: 45f64.to_radians(),
            depth_noise: 5e-4,
        }
    }
}

impl CameraIntrinsics {
    /// Focal length, pixels.
    pub fn focal(&self) -> Real {
        0.5 * self.height as Real / (0.5 * self.fov_y).tan()
    }
}

/// How the cameras of a view set are placed.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewConfig {
    /// Camera elevation above the table plane, seen from the object's centre, radians
    /// (lowest, highest).
    pub elevation: (Real, Real),
    /// Camera distance from the object's centre, metres (nearest, farthest).
    pub distance: (Real, Real),
    /// The camera model.
    pub intrinsics: CameraIntrinsics,
}

impl Default for ViewConfig {
    /// Elevation 20–70°, distance 0.4–0.7 m, [`CameraIntrinsics::default`].
    fn default() -> Self {
        Self {
            elevation: (20f64.to_radians(), 70f64.to_radians()),
            distance: (0.4, 0.7),
            intrinsics: CameraIntrinsics::default(),
        }
    }
}

/// One rendered view: the camera and the points it saw (world frame).
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Camera to world (OpenCV frame: +z forward, +y down in the image).
    pub camera: Iso3,
    /// Observed points, world frame, metres.
    pub points: Vec<Point3>,
    /// Unit surface normals at the points, facing the camera.
    pub normals: Vec<Vec3>,
}

/// Points closer to the table than this are left out of a complete cloud, metres: no camera
/// sees the face the object stands on.
pub const TABLE_MARGIN: Real = 0.002;

/// The complete cloud of `object` placed by `body_to_world`: what cameras all around it would
/// see, `n` Poisson-disk samples of its surface (deterministic in `seed`) with the points
/// within [`TABLE_MARGIN`] of the table left out, and their outward normals (world frame).
/// The dataset's complete clouds and `infer`'s observed cloud of a mesh both come from here.
pub fn complete_cloud(
    object: &Object,
    body_to_world: &Iso3,
    n: usize,
    seed: u64,
) -> Result<(Vec<Point3>, Vec<Vec3>), SampleError> {
    sample_above_table(object, body_to_world, n, TABLE_MARGIN, seed)
}

/// `n` Poisson-disk samples of `object`'s surface placed by `body_to_world` (deterministic in
/// `seed`), world frame, in sampling order, with the points lower than `margin` above the
/// table left out, and their outward normals.
pub fn sample_above_table(
    object: &Object,
    body_to_world: &Iso3,
    n: usize,
    margin: Real,
    seed: u64,
) -> Result<(Vec<Point3>, Vec<Vec3>), SampleError> {
    Ok(sample_poisson_count(&object.mesh, n, seed)?
        .iter()
        .map(|s| {
            (
                body_to_world * s.point,
                (body_to_world.rotation * s.normal).normalize(),
            )
        })
        .filter(|(p, _)| p.z >= margin)
        .unzip())
}

/// The camera at `eye` looking at `target`, image +y pointing as close to world −z (down) as
/// the view allows. `eye` and `target` must differ.
pub fn look_at(eye: &Point3, target: &Point3) -> Iso3 {
    let z = (target - eye).normalize();
    // World up projected off the optical axis; straight down or up falls back to world y.
    let up = if z.cross(&Vec3::z()).norm() > 1e-9 {
        Vec3::z()
    } else {
        Vec3::y()
    };
    let x = z.cross(&up).normalize();
    let y = z.cross(&x);
    let rot =
        nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    Iso3::from_parts(eye.coords.into(), UnitQuat::from_rotation_matrix(&rot))
}

/// `count` cameras around `target` (module docs), deterministic in `seed`.
pub fn sample_cameras(target: &Point3, count: usize, cfg: &ViewConfig, seed: u64) -> Vec<Iso3> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|k| {
            let azimuth =
                std::f64::consts::TAU * (k as Real + rng.random::<Real>()) / count as Real;
            let el = lerp(cfg.elevation, rng.random::<Real>());
            let dist = lerp(cfg.distance, rng.random::<Real>());
            let dir = Vec3::new(el.cos() * azimuth.cos(), el.cos() * azimuth.sin(), el.sin());
            look_at(&(target + dist * dir), target)
        })
        .collect()
}

fn lerp((a, b): (Real, Real), t: Real) -> Real {
    a + (b - a) * t
}

/// The cloud `camera` sees of `object` placed by `body_to_world` ([`render`]); `None` for an
/// object known only as a point cloud (it has no surface to cast rays at).
pub fn render_object(
    object: &Object,
    body_to_world: &Iso3,
    camera: &Iso3,
    intrinsics: &CameraIntrinsics,
    seed: u64,
) -> Option<View> {
    let mesh = object.sdf.mesh()?.trimesh()?;
    Some(render(mesh, body_to_world, camera, intrinsics, seed))
}

/// The cloud `camera` sees of `mesh` (body frame) placed by `body_to_world` on the table
/// z = 0 (module docs); `seed` draws the depth noise. Only pixels whose ray can reach the
/// mesh's bounding box are cast.
pub fn render(
    mesh: &TriMesh,
    body_to_world: &Iso3,
    camera: &Iso3,
    intrinsics: &CameraIntrinsics,
    seed: u64,
) -> View {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f = intrinsics.focal();
    let (cx, cy) = (
        0.5 * intrinsics.width as Real,
        0.5 * intrinsics.height as Real,
    );
    let (u_range, v_range) = pixel_window(mesh, body_to_world, camera, intrinsics);
    let eye = Point3::from(camera.translation.vector);
    let axis = camera.rotation * Vec3::z();
    let world_to_body = body_to_world.inverse();
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for v in v_range {
        for u in u_range.clone() {
            let local =
                Vec3::new((u as Real + 0.5 - cx) / f, (v as Real + 0.5 - cy) / f, 1.0).normalize();
            let d = camera.rotation * local;
            let ray = Ray::new(
                to_glam(&(world_to_body * eye)),
                vec_to_glam(&(world_to_body.rotation * d)),
            );
            let Some(hit) = mesh.cast_local_ray_and_get_normal(&ray, Real::MAX, false) else {
                continue;
            };
            let t = hit.time_of_impact;
            // The table plane z = 0, where the ray crosses it before the object, hides it.
            let t_table = -eye.z / d.z;
            if t_table > 0.0 && t_table < t {
                continue;
            }
            let cos = d.dot(&axis);
            let depth = t * cos + intrinsics.depth_noise * gaussian(&mut rng);
            points.push(eye + d * (depth / cos));
            let n = body_to_world.rotation * vec_from_glam(hit.normal);
            normals.push(if n.dot(&d) > 0.0 { -n } else { n }.normalize());
        }
    }
    View {
        camera: *camera,
        points,
        normals,
    }
}

/// The pixel rectangle covering the projection of the mesh's bounding box (all pixels when
/// a corner lies behind the camera).
fn pixel_window(
    mesh: &TriMesh,
    body_to_world: &Iso3,
    camera: &Iso3,
    intrinsics: &CameraIntrinsics,
) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let all = (0..intrinsics.width, 0..intrinsics.height);
    let aabb = mesh.local_aabb();
    let (lo, hi) = (aabb.mins, aabb.maxs);
    let f = intrinsics.focal();
    let (cx, cy) = (
        0.5 * intrinsics.width as Real,
        0.5 * intrinsics.height as Real,
    );
    let (mut umin, mut umax, mut vmin, mut vmax) = (
        Real::INFINITY,
        Real::NEG_INFINITY,
        Real::INFINITY,
        Real::NEG_INFINITY,
    );
    for k in 0..8 {
        let corner = Point3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        );
        let c = camera.inverse_transform_point(&(body_to_world * corner));
        if c.z <= 1e-6 {
            return all;
        }
        let (u, v) = (f * c.x / c.z + cx, f * c.y / c.z + cy);
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    }
    let clamp = |x: Real, n: usize| x.clamp(0.0, n as Real) as usize;
    (
        clamp(umin.floor(), intrinsics.width)..clamp(umax.ceil() + 1.0, intrinsics.width),
        clamp(vmin.floor(), intrinsics.height)..clamp(vmax.ceil() + 1.0, intrinsics.height),
    )
}

/// A standard normal draw (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> Real {
    let u1: Real = 1.0 - rng.random::<Real>();
    let u2: Real = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}
