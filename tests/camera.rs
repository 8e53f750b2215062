//! The virtual depth camera against analytic scenes: a box face seen head-on, a sphere seen
//! from above, noise statistics, table occlusion and the view sampler.

use dexgrasp::geometry::camera::{
    look_at, render_object, sample_cameras, CameraIntrinsics, ViewConfig,
};
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::primitives::{box_mesh, sphere_mesh};
use dexgrasp::math::{Iso3, Point3, Real, Vec3};

fn quiet() -> CameraIntrinsics {
    CameraIntrinsics {
        depth_noise: 0.0,
        ..CameraIntrinsics::default()
    }
}

/// A 6 × 4 × 10 cm box (half extents 3, 2, 5 cm) standing on the table, centred on the z axis.
fn standing_box() -> (Object, Iso3) {
    let mesh = box_mesh("test:box", [0.03, 0.02, 0.05]);
    (
        Object::from_mesh("box", mesh, Iso3::identity(), 0.2),
        Iso3::translation(0.0, 0.0, 0.05),
    )
}

#[test]
fn look_at_points_the_optical_axis_at_the_target_with_the_image_down_along_world_down() {
    let cam = look_at(&Point3::new(0.5, 0.0, 0.05), &Point3::new(0.0, 0.0, 0.05));
    let (x, y, z) = (
        cam.rotation * Vec3::x(),
        cam.rotation * Vec3::y(),
        cam.rotation * Vec3::z(),
    );
    assert!((z - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
    assert!((y - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    assert!((x.cross(&y) - z).norm() < 1e-12, "right-handed");
    // Straight down still gives a valid frame.
    let cam = look_at(&Point3::new(0.0, 0.0, 0.6), &Point3::origin());
    assert!((cam.rotation * Vec3::z() - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
}

#[test]
fn a_box_face_seen_head_on_is_a_flat_patch_with_the_pinhole_pixel_count() {
    let (object, pose) = standing_box();
    let intr = quiet();
    let d = 0.5;
    let cam = look_at(
        &Point3::new(0.03 + d, 0.0, 0.05),
        &Point3::new(0.0, 0.0, 0.05),
    );
    let view = render_object(&object, &pose, &cam, &intr, 0).unwrap();
    // Only the +x face is visible: every point on the plane x = 3 cm, inside the face, with
    // the face's normal.
    assert!(!view.points.is_empty());
    for (p, n) in view.points.iter().zip(&view.normals) {
        assert!((p.x - 0.03).abs() < 1e-9, "{p}");
        assert!(
            p.y.abs() <= 0.02 + 1e-9 && p.z >= -1e-9 && p.z <= 0.1 + 1e-9,
            "{p}"
        );
        assert!((n - Vec3::x()).norm() < 1e-9, "{n}");
    }
    // A face of 4 × 10 cm at 0.5 m covers (0.04·f/d)(0.10·f/d) pixels, f = 240/tan(22.5°).
    let f = intr.focal();
    assert!((f - 240.0 / (22.5f64.to_radians()).tan()).abs() < 1e-9);
    let expect = (0.04 * f / d) * (0.10 * f / d);
    let got = view.points.len() as Real;
    assert!((got - expect).abs() < 0.05 * expect, "{got} vs {expect}");
}

#[test]
fn depth_noise_is_gaussian_along_the_optical_axis_with_the_stated_sigma() {
    let (object, pose) = standing_box();
    let sigma = 5e-4;
    let intr = CameraIntrinsics {
        depth_noise: sigma,
        ..CameraIntrinsics::default()
    };
    let cam = look_at(&Point3::new(0.53, 0.0, 0.05), &Point3::new(0.0, 0.0, 0.05));
    let view = render_object(&object, &pose, &cam, &intr, 7).unwrap();
    // Head-on, depth is −x: the offsets from the face are the noise itself.
    let e: Vec<Real> = view.points.iter().map(|p| p.x - 0.03).collect();
    let n = e.len() as Real;
    let mean = e.iter().sum::<Real>() / n;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<Real>() / n).sqrt();
    assert!(mean.abs() < 4.0 * sigma / n.sqrt(), "mean {mean}");
    assert!((sd - sigma).abs() < 0.05 * sigma, "sd {sd}");
    // Each point stays on its pixel's ray.
    let eye = Point3::from(cam.translation.vector);
    let quiet_view = render_object(&object, &pose, &cam, &quiet(), 7).unwrap();
    assert_eq!(quiet_view.points.len(), view.points.len());
    for (a, b) in view.points.iter().zip(&quiet_view.points) {
        let (da, db) = ((a - eye).normalize(), (b - eye).normalize());
        assert!((da - db).norm() < 1e-9);
    }
    // The same seed renders the same cloud; another seed other noise.
    assert_eq!(render_object(&object, &pose, &cam, &intr, 7).unwrap(), view);
    assert_ne!(render_object(&object, &pose, &cam, &intr, 8).unwrap(), view);
}

#[test]
fn a_sphere_seen_from_above_gives_its_near_cap_only_and_nothing_below_the_table() {
    let r = 0.04;
    let mesh = sphere_mesh("test:sphere", r, 48);
    let object = Object::from_mesh("sphere", mesh, Iso3::identity(), 0.1);
    let centre = Point3::new(0.0, 0.0, r);
    let pose = Iso3::translation(0.0, 0.0, r);
    let eye = centre + 0.5 * Vec3::new(50f64.to_radians().cos(), 0.0, 50f64.to_radians().sin());
    let cam = look_at(&eye, &centre);
    let view = render_object(&object, &pose, &cam, &quiet(), 1).unwrap();
    assert!(view.points.len() > 500, "{}", view.points.len());
    for (p, n) in view.points.iter().zip(&view.normals) {
        // On the (faceted) sphere, facing the camera.
        assert!(((p - centre).norm() - r).abs() < 1e-3, "{p}");
        assert!(n.dot(&(eye - p)) > 0.0);
        assert!(p.z >= 0.0);
    }
    // A camera below the table sees nothing of an object on it.
    let under = look_at(&Point3::new(0.3, 0.0, -0.2), &centre);
    let hidden = render_object(&object, &pose, &under, &quiet(), 1).unwrap();
    assert!(hidden.points.is_empty(), "{}", hidden.points.len());
}

#[test]
fn sampled_cameras_spread_around_the_target_within_the_elevation_and_distance_ranges() {
    let cfg = ViewConfig::default();
    let target = Point3::new(0.0, 0.0, 0.05);
    let cams = sample_cameras(&target, 8, &cfg, 3);
    assert_eq!(cams.len(), 8);
    assert_eq!(cams, sample_cameras(&target, 8, &cfg, 3));
    assert_ne!(cams, sample_cameras(&target, 8, &cfg, 4));
    for (k, cam) in cams.iter().enumerate() {
        let eye = Point3::from(cam.translation.vector);
        let v = eye - target;
        let dist = v.norm();
        let el = (v.z / dist).asin();
        let az = v.y.atan2(v.x).rem_euclid(std::f64::consts::TAU);
        assert!(dist >= cfg.distance.0 - 1e-12 && dist <= cfg.distance.1 + 1e-12);
        assert!(el >= cfg.elevation.0 - 1e-12 && el <= cfg.elevation.1 + 1e-12);
        // One camera per azimuth sector of 45°.
        assert_eq!((az / (std::f64::consts::TAU / 8.0)).floor() as usize, k);
        // Looking at the target.
        assert!(((cam.rotation * Vec3::z()) + v / dist).norm() < 1e-12);
    }
}
