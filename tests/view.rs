//! Single camera views (`infer --cloud` on one view): the real scans in their most probable
//! rest pose rendered from one camera like gen_dataset's views, the shadow volume built from
//! the view (closed, holding the true object, leaving the space in front of the surface
//! free), the camera estimated from the normals, and grasps planned on the view that must
//! hold on the true mesh.

mod common;

use dexgrasp::geometry::camera::{look_at, render_object, CameraIntrinsics};
use dexgrasp::geometry::cloud::shadow::{
    estimate_camera, shadow_mesh, ObservedView, ShadowConfig, ViewContact,
};
use dexgrasp::geometry::cloud::{CloudSurfaceConfig, PointCloud};
use dexgrasp::geometry::mesh::Mesh;
use dexgrasp::geometry::mesh_io::validate;
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::patch::{patch_normal, PatchConfig};
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::geometry::sample::sample_poisson_count;
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::grasp::certify::{certify, CertifyConfig, CertifyOptions, Check};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::collision::Obstacle;
use dexgrasp::hand::{HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real, Vec3};
use dexgrasp::pipeline::plan_grasps::{observed_cloud, PlanConfig};
use dexgrasp::pipeline::proposers::AnalyticConfig;
use std::time::Instant;

/// One real scan in its most probable rest pose and the view one camera has of it.
struct Fixture {
    object: Object,
    pose: Iso3,
    world: Mesh,
    eye: Point3,
    cloud: PointCloud,
}

impl Fixture {
    /// The view as `infer --cloud --camera` takes it: the shadow volume with the default
    /// settings, camera at the true eye.
    fn shadow_object(&self, name: &str) -> Object {
        Object::from_view(
            name,
            self.cloud.clone(),
            Some(self.eye),
            None,
            CloudSurfaceConfig::default(),
            &ShadowConfig::default(),
        )
        .unwrap()
    }
}

/// The scan `name` seen from elevation 45° and `azimuth_deg`, 0.5 m from its centre, with the
/// renderer's default camera (640 × 480, 45° field of view, 0.5 mm depth noise).
fn view_of(name: &str, azimuth_deg: Real) -> Fixture {
    view_from(name, azimuth_deg, 45.0)
}

/// [`view_of`] from elevation `elevation_deg`.
fn view_from(name: &str, azimuth_deg: Real, elevation_deg: Real) -> Fixture {
    let object = Object::from_catalogue(name, Some(&common::ycb_dir())).unwrap();
    let pose =
        stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0].body_to_world;
    let world = object.mesh.transformed(&pose);
    let (lo, hi) = world.aabb().unwrap();
    let centre = Point3::from((lo.coords + hi.coords) / 2.0);
    let (el, az) = (elevation_deg.to_radians(), azimuth_deg.to_radians());
    let eye = centre + 0.5 * Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    let view = render_object(
        &object,
        &pose,
        &look_at(&eye, &centre),
        &CameraIntrinsics::default(),
        7,
    )
    .unwrap();
    let cloud = PointCloud::new(format!("view of {name}"), view.points, Some(view.normals));
    Fixture {
        object,
        pose,
        world,
        eye,
        cloud,
    }
}

#[test]
fn shadow_volume_is_closed_holds_the_true_object_and_leaves_the_front_free() {
    for (name, az) in [("005_tomato_soup_can", 30.0), ("006_mustard_bottle", 200.0)] {
        let f = view_of(name, az);
        let start = Instant::now();
        let view = f.shadow_object(name);
        let seconds = start.elapsed().as_secs_f64();
        let topo = validate(&view.mesh).unwrap();
        assert!(topo.is_watertight_manifold(), "{name}: {topo:?}");
        assert_eq!(topo.degenerate_faces, 0, "{name}");
        assert!(view.mesh.volume() > 0.0, "{name}: outward faces");
        let observed = view.observed.as_ref().expect("a view");
        let spacing = observed.tolerance / 2.5;

        // Every surface point of the true object is inside the shadow or on its surface.
        let truth = sample_poisson_count(&f.world, 4000, 1).unwrap();
        let mut worst = Real::NEG_INFINITY;
        for s in &truth {
            worst = worst.max(view.sdf.signed_distance(&s.point));
        }
        // In front of the observed surface is free: 3 mm out along each point's normal, and
        // 1 cm towards the camera along its ray. A few are not, by design: where a pixel
        // holds a near rim and a farther surface (the can's recessed lid), the front is the
        // rim and the joining slope closes the space below it.
        let (mut normal_out, mut ray_out) = (0usize, 0usize);
        for (p, n) in observed.points.iter().zip(&observed.normals) {
            normal_out += usize::from(view.sdf.signed_distance(&(p + 0.003 * n)) > 0.0);
            let q = p + 0.01 * (f.eye - p).normalize();
            ray_out += usize::from(view.sdf.signed_distance(&q) > 0.0);
        }
        let count = observed.points.len() as Real;
        let (normal_out, ray_out) = (normal_out as Real / count, ray_out as Real / count);
        eprintln!(
            "{name}: {} points, spacing {:.2} mm, shadow {} faces in {seconds:.2} s; true surface at most {:.2} mm outside; outside: {:.2} % of the points 3 mm out along their normals, {:.2} % 1 cm along their rays",
            observed.points.len(),
            1e3 * spacing,
            view.mesh.faces.len(),
            1e3 * worst,
            100.0 * normal_out,
            100.0 * ray_out
        );
        assert!(
            worst <= 0.002,
            "{name}: the true surface is {worst} m outside the shadow"
        );
        assert!(
            normal_out > 0.99 && ray_out > 0.99,
            "{name}: {normal_out} {ray_out}"
        );
        assert!(seconds < 5.0, "{name}: {seconds} s");

        // The same front without the implicit surface: still closed.
        let raw = shadow_mesh(
            &observed.points,
            &f.eye,
            None,
            &ShadowConfig::default(),
            name,
        )
        .unwrap();
        assert!(validate(&raw).unwrap().is_watertight_manifold());
    }
}

#[test]
fn the_camera_is_estimated_from_the_normals_of_a_view_and_a_complete_cloud_is_not_a_view() {
    let mut worst: Real = 0.0;
    for (name, az) in [
        ("003_cracker_box", 10.0),
        ("005_tomato_soup_can", 120.0),
        ("006_mustard_bottle", 250.0),
    ] {
        let f = view_of(name, az);
        let points = &f.cloud.points;
        let centroid =
            Point3::from(points.iter().map(|p| p.coords).sum::<Vec3>() / points.len() as Real);
        // Given normals (rendered) and normals estimated from the points alone.
        let estimated = f.cloud.clone();
        let estimated = PointCloud::new("no normals", estimated.points, None)
            .with_normals(16)
            .unwrap();
        for normals in [
            f.cloud.normals.clone().unwrap(),
            estimated.normals.clone().unwrap(),
        ] {
            let est = estimate_camera(points, &normals).unwrap();
            let angle = (est.eye - centroid).angle(&(f.eye - centroid)).to_degrees();
            eprintln!(
                "{name}: estimated camera {angle:.1}° off, {:.0} % of the normals face it",
                100.0 * est.facing
            );
            assert!(est.is_single_view(), "{name}: {}", est.facing);
            worst = worst.max(angle);
        }
    }
    assert!(worst < 40.0, "{worst}°");

    // A complete cloud keeps the whole-surface treatment.
    let object = Object::from_catalogue("005_tomato_soup_can", Some(&common::ycb_dir())).unwrap();
    let pose =
        stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0].body_to_world;
    let (points, normals) =
        dexgrasp::geometry::camera::complete_cloud(&object, &pose, 4000, 0).unwrap();
    let est = estimate_camera(&points, &normals).unwrap();
    assert!(!est.is_single_view(), "{}", est.facing);
    let cloud = PointCloud::new("complete", points, Some(normals));
    let o = Object::from_view(
        "complete",
        cloud,
        None,
        None,
        CloudSurfaceConfig::default(),
        &ShadowConfig::default(),
    )
    .unwrap();
    // A complete cloud: planned on the closed mesh of its fitted surface, no view kept.
    assert!(o.observed.is_none() && o.cloud_surface().is_some() && o.sdf.mesh().is_some());
    assert!(dexgrasp::geometry::topology::is_boundary_free(&o.mesh));
}

#[test]
fn bad_cameras_are_errors_naming_the_flag() {
    let f = view_of("005_tomato_soup_can", 30.0);
    let centroid = Point3::from(
        f.cloud.points.iter().map(|p| p.coords).sum::<Vec3>() / f.cloud.points.len() as Real,
    );
    for eye in [
        centroid,
        Point3::new(Real::NAN, 0.0, 0.3),
        Point3::new(0.3, 0.0, -0.1),
        centroid + Vec3::new(0.0, 0.0, 0.01),
    ] {
        let e = Object::from_view(
            "can",
            f.cloud.clone(),
            Some(eye),
            None,
            CloudSurfaceConfig::default(),
            &ShadowConfig::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("--camera"), "{e}");
    }
}

/// Plans on the view with the analytic proposer and re-certifies every certified grasp from
/// its final configuration against the true mesh in the same pose.
#[test]
fn grasps_certified_on_a_view_hold_on_the_true_mesh() {
    let hand = HandModel::allegro_right();
    let mut certified_total = 0;
    // Views whose outline offers opposed contacts; from az 30° the can (lying) and from
    // 200° the bottle show none within the friction cone (no triple survives the QP).
    let mut on_truth = 0;
    for (name, az) in [("005_tomato_soup_can", 90.0), ("006_mustard_bottle", 90.0)] {
        let f = view_of(name, az);
        let view = f.shadow_object(name);
        let scene = Scene::new(&hand, &view, Iso3::identity());
        let mut proposer = common::default_analytic(&scene);
        let config = PlanConfig {
            grasps: 3,
            max_samples: 48,
            ..PlanConfig::default()
        };
        let report = common::analytic_run(&scene, &mut proposer, &config);
        eprintln!(
            "{name}: {} certified of {} samples, {} grasps; rejections {:?}",
            report.certified,
            report.z_samples,
            report.grasps.len(),
            report.rejections
        );
        let truth = Scene::new(&hand, &f.object, f.pose);
        let cfg_view = CertifyConfig::for_scene(&scene);
        let cfg_true = CertifyConfig::for_scene(&truth);
        let names: Vec<&str> = hand.joints.iter().map(|j| j.name.as_str()).collect();
        for g in &report.grasps {
            let q = g.record.to_config(&names).unwrap();
            assert!(certify(&scene, &q, &cfg_view).unwrap().certified);
            let cert = certify(&truth, &q, &cfg_true).unwrap();
            // No hand shape enters the true object beyond the clearance tolerance (the pads
            // may press in as deep as their sphere's band).
            let kin = Kinematics::new(&hand, &q);
            for c in truth
                .collider
                .evaluate(&hand, &kin, Some(&truth.object_collider), true)
            {
                let shape = &truth.collider.shapes[c.shape];
                if c.obstacle == Obstacle::Object && shape.fingertip.is_none() {
                    assert!(
                        c.distance >= -cfg_true.clearance_tol,
                        "{name}: link {} {} mm into the true object",
                        hand.links[shape.link].name,
                        -1e3 * c.distance
                    );
                }
            }
            // Each contact lies within the band of the true surface.
            for (d, tip) in cert
                .metrics
                .tip_signed_distances
                .iter()
                .zip(&cert.tip_centers)
            {
                assert!(
                    *d >= cfg_true.d_min - 1e-3 && *d <= cfg_true.d_max + 1e-3,
                    "{name}: tip at {tip} is {} mm from the true surface, band [{}, {}] mm",
                    1e3 * d,
                    1e3 * cfg_true.d_min,
                    1e3 * cfg_true.d_max
                );
            }
            let object_failures: Vec<_> = cert
                .failures
                .iter()
                .filter(|x| x.check == Check::ObjectClearance)
                .collect();
            assert!(object_failures.is_empty(), "{name}: {object_failures:?}");
            eprintln!(
                "{name}: on the true mesh certified {} ({})",
                cert.certified,
                cert.failure_summary()
            );
            on_truth += usize::from(cert.certified);
        }
        certified_total += report.grasps.len();
    }
    assert!(certified_total > 0, "no grasp certified on either view");
    // Measured: 6 of 6 (the margin on the true mesh is the one check a view cannot bound).
    assert!(
        2 * on_truth >= certified_total,
        "{on_truth} of {certified_total} certify on the true mesh"
    );
}

/// Where the camera sees a smooth side edge-on (the outline, where contacts that oppose each
/// other lie), the shadow's surface turns as little as the object does: the walls follow the
/// smoothed outline, not the pixel staircase (whose walls turned 90° a pixel and gave these
/// patches about 50° of variation), and smoothing folds no face.
#[test]
fn the_shadow_is_smooth_on_the_outline_of_a_smooth_side() {
    // The lying can seen across its axis: its outline runs along both sides, at x = ±r.
    let name = "005_tomato_soup_can";
    let f = view_of(name, 270.0);
    let view = f.shadow_object(name);
    let observed = view.observed.as_ref().expect("a view");
    let (lo, hi) = f.world.aabb().unwrap();
    let cfg = PatchConfig::default();
    let (mut outline, mut stable, mut worst_true) = (0usize, 0usize, 0.0 as Real);
    for (p, n) in observed.points.iter().zip(&observed.normals) {
        let grazing = n.dot(&(f.eye - p).normalize()).abs() < 5f64.to_radians().sin();
        // Away from the lid and the bottom rims, where the can itself is not smooth.
        let side = p.y > lo.y + 0.02 && p.y < hi.y - 0.02 && p.z > 0.02;
        if !(grazing && side) {
            continue;
        }
        outline += 1;
        let on_view = patch_normal(&view.sdf, p, cfg.radius).unwrap();
        stable += usize::from(on_view.is_stable(&cfg));
        let body = f.pose.inverse_transform_point(p);
        worst_true = worst_true.max(
            patch_normal(&f.object.sdf, &body, cfg.radius)
                .unwrap()
                .variation,
        );
    }
    eprintln!(
        "{name}: {stable} of {outline} outline points stable on the shadow (the true can turns at most {:.1}° there)",
        worst_true.to_degrees()
    );
    assert!(outline >= 20, "{outline} outline points");
    assert!(worst_true < cfg.max_variation);
    // Measured: 20 of 27 (8 of 27 on the staircase).
    assert!(3 * stable >= 2 * outline, "{stable} of {outline} stable");
    // No fold: 3 mm out along the normals of the observed points is outside the shadow, but
    // for the few below a near rim (the first test).
    let out = observed
        .points
        .iter()
        .zip(&observed.normals)
        .filter(|(p, n)| view.sdf.signed_distance(&(*p + 0.003 * *n)) > 0.0)
        .count();
    eprintln!("{out} of {} points free 3 mm out", observed.points.len());
    assert!(out as Real > 0.99 * observed.points.len() as Real);
}

/// `infer --camera` with a value that is not a position, or a camera that cannot have seen
/// the cloud, is a usage error (exit 2) naming the flag.
#[test]
fn infer_camera_flag_errors_are_clear() {
    let f = view_of("005_tomato_soup_can", 30.0);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("view.xyz");
    let text: String = f
        .cloud
        .points
        .iter()
        .map(|p| format!("{} {} {}\n", p.x, p.y, p.z))
        .collect();
    std::fs::write(&path, text).unwrap();
    for camera in ["0.3 0", "0.3 nan 0.4", "a b c", "0.3 0 -0.2", "0 0 0.05"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_infer"))
            .arg("--cloud")
            .arg(&path)
            .args(["--camera", camera, "--proposer", "analytic", "--out"])
            .arg(dir.path().join("g.json"))
            .env(
                dexgrasp::geometry::cache::CACHE_ENV,
                concat!(env!("CARGO_TARGET_TMPDIR"), "/derived-cache"),
            )
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{camera}: {stderr}");
        assert!(stderr.contains("--camera"), "{camera}: {stderr}");
    }
}

/// `ObservedView::normal_spread` against the analytic answer on an edge seen as two faces: the
/// top z = 0 (x ≤ 0, normal +z) and the side x = 0 (z ≤ 0, normal +x), points 1 mm apart. Within
/// a 4 mm patch, a point 10 mm from the edge sees only the top (0°), one 2 mm from it sees the
/// side too (90° from +z), and the bisector normal at the edge is 45° from both.
#[test]
fn observed_normals_turning_across_a_patch_are_measured_exactly() {
    let mut points = Vec::new();
    let mut normals = Vec::new();
    for i in 0..=30 {
        for j in -10..=10 {
            let (a, b) = (-1e-3 * i as Real, 1e-3 * j as Real);
            points.push(Point3::new(a, b, 0.0));
            normals.push(Vec3::z());
            if i > 0 {
                points.push(Point3::new(0.0, b, a));
                normals.push(Vec3::x());
            }
        }
    }
    let view = ObservedView::new(Point3::new(0.3, 0.0, 0.3), points, normals, 2e-3).unwrap();
    let r = 4e-3;
    let far = view.normal_spread(&Point3::new(-0.010, 0.0, 0.0), &Vec3::z(), r);
    assert!(far.abs() < 1e-12, "{far}");
    let near = view.normal_spread(&Point3::new(-0.002, 0.0, 0.0), &Vec3::z(), r);
    assert!(
        (near.to_degrees() - 90.0).abs() < 1e-9,
        "{}",
        near.to_degrees()
    );
    let bisector = Vec3::new(1.0, 0.0, 1.0).normalize();
    let edge = view.normal_spread(&Point3::origin(), &bisector, r);
    assert!(
        (edge.to_degrees() - 45.0).abs() < 1e-9,
        "{}",
        edge.to_degrees()
    );
    assert!(view
        .normal_spread(&Point3::new(0.5, 0.0, 0.0), &Vec3::z(), r)
        .is_nan());
    // The mean normal at the edge, within 4.5 mm (no point at that distance): 39 floor points
    // (i = 0..=4, i² + j² ≤ 20) and 30 wall points (i = 1..=4), so it leans atan(30/39) from
    // the floor's normal, 45° − 37.57° from the bisector.
    let turn = view.mean_normal_turn(&Point3::origin(), &bisector, 4.5e-3);
    let expected = 45.0 - (30.0 as Real).atan2(39.0).to_degrees();
    assert!(
        (turn.to_degrees() - expected).abs() < 1e-9,
        "{} vs {expected}",
        turn.to_degrees()
    );
    // Along the normal from the nearest observed point: a contact on the floor lies in its
    // plane, one 2 mm above it (a cover over a recess) 2 mm off, one beside it none.
    let on = view.normal_offset(&Point3::new(-0.0104, 0.0003, 0.0), &Vec3::z());
    let above = view.normal_offset(&Point3::new(-0.010, 0.0, 0.002), &Vec3::z());
    let beside = view.normal_offset(&Point3::new(-0.0105, 0.0, 0.0), &Vec3::z());
    assert!(on.abs() < 1e-12 && beside.abs() < 1e-12, "{on} {beside}");
    assert!((above - 0.002).abs() < 1e-12, "{above}");
    let flat = view.mean_normal_turn(&Point3::new(-0.010, 0.0, 0.0), &Vec3::z(), r);
    assert!(flat.abs() < 1e-7, "{flat}");
    assert!(view
        .mean_normal_turn(&Point3::new(0.5, 0.0, 0.0), &Vec3::z(), r)
        .is_nan());
}

/// `ViewContact::bounded` on points 1 mm apart in the plane z = 0, one of them (under the
/// contacts) raised 0.3 mm as a noisy depth would: 1.2 mm above the plane a contact is bounded,
/// 1.3 mm above it is not, though its nearest point, the raised one, puts it only 1.0 mm off
/// (well within `MAX_OBSERVED_NORMAL_OFFSET`); the patch's 45 points average the noise away.
#[test]
fn a_contact_off_the_patch_mean_is_refused_whatever_its_nearest_point_says() {
    let mut points = Vec::new();
    for i in -10..=10 {
        for j in -10..=10 {
            let z = if i == 0 && j == 0 { 0.3e-3 } else { 0.0 };
            points.push(Point3::new(1e-3 * i as Real, 1e-3 * j as Real, z));
        }
    }
    let normals = vec![Vec3::z(); points.len()];
    let view = ObservedView::new(Point3::new(0.0, 0.0, 0.4), points, normals, 2.5e-3).unwrap();
    let r = 4e-3;
    // 45 points lie within 4 mm of a contact 1.2 or 1.3 mm up (i² + j² ≤ 14), the raised
    // one among them.
    let mean_z = 0.3e-3 / 45.0;
    let low = view.measure(&Point3::new(0.0, 0.0, 1.2e-3), &Vec3::z(), r);
    assert!(
        (low.patch_offset - (1.2e-3 - mean_z)).abs() < 1e-12,
        "{}",
        low.patch_offset
    );
    assert!(low.bounded() && low.holds(view.tolerance, 20f64.to_radians()));
    let high = view.measure(&Point3::new(0.0, 0.0, 1.3e-3), &Vec3::z(), r);
    assert!((high.offset - 1.0e-3).abs() < 1e-12, "{}", high.offset);
    assert!(high.on_surface() && high.near(view.tolerance) && high.agrees());
    assert!((high.patch_offset - (1.3e-3 - mean_z)).abs() < 1e-12);
    assert!(!high.bounded() && !high.holds(view.tolerance, 20f64.to_radians()));
    // No observed point in the patch: nothing to bound it by.
    let away = view.measure(&Point3::new(0.05, 0.0, 0.0), &Vec3::z(), r);
    assert!(away.patch_offset.is_nan() && !away.bounded());
    // The certificate says so in one message instead of three measures of NaN.
    assert!(away.patch_empty() && !away.steady(1.0) && !away.agrees());
    assert!(!low.patch_empty() && !high.patch_empty());
}

#[test]
fn the_proposers_view_checks_keep_seen_contacts_and_drop_hidden_ones() {
    use dexgrasp::pipeline::proposers::Chain;
    let f = view_of("005_tomato_soup_can", 90.0);
    let view = f.shadow_object("005_tomato_soup_can");
    let hand = HandModel::allegro_right();
    let scene = Scene::new(&hand, &view, Iso3::identity());
    let chain = Chain::new(
        &scene,
        &CertifyOptions::default(),
        &AnalyticConfig::default(),
        0,
    );
    let observed = view.observed.as_ref().unwrap();
    let (lo, hi) = f.world.aabb().unwrap();
    let centre = Point3::from((lo.coords + hi.coords) / 2.0);
    let toward = Vec3::new(f.eye.x - centre.x, f.eye.y - centre.y, 0.0).normalize();
    // The observed point nearest the side facing the camera, with its own normal: seen.
    let half = 0.5 * (hi - lo).dot(&toward.abs());
    let front = centre + toward * half;
    let k = (0..observed.points.len())
        .min_by(|&a, &b| {
            let d = |i: usize| (observed.points[i] - front).norm();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    let (p, n) = (observed.points[k], observed.normals[k]);
    assert!((p - front).norm() < 0.005, "{p:?} {front:?}");
    assert!(chain.observed_ok(&scene, &p, &n));
    // The same point with a normal 30° off the observed ones: the spread check fails.
    let axis = n.cross(&Vec3::z()).normalize();
    let tilted =
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 0.52) * n;
    assert!(!chain.observed_ok(&scene, &p, &tilted));
    // The far side of the can, hidden from the camera: no observed point near it.
    let back = centre - toward * half;
    assert!(!chain.observed_ok(&scene, &back, &-toward));
    // An object seen whole has no view checks.
    let whole = Scene::new(&hand, &f.object, f.pose);
    assert!(chain.observed_ok(&whole, &back, &-toward));
}

#[test]
fn mixed_leads_with_the_analytic_chain_on_a_view_and_with_the_cvae_on_a_whole_object() {
    use dexgrasp::pipeline::plan_grasps::{plan_sources, Proposers};
    use dexgrasp::pipeline::proposers::ProposalSource;
    let hand = HandModel::allegro_right();
    let name = "005_tomato_soup_can";
    let f = view_of(name, 90.0);
    let view = f.shadow_object(name);
    let on_view = Scene::new(&hand, &view, Iso3::identity());
    let whole = Scene::new(&hand, &f.object, f.pose);
    let (mut a, mut b) = (common::Hopeless(0), common::Hopeless(0));
    assert_eq!(
        Proposers::mixed(&whole, &mut a, &mut b).primary.source,
        ProposalSource::Cvae
    );
    let mut analytic = common::default_analytic(&on_view);
    let mut cvae = common::Hopeless(0);
    let proposers = Proposers::mixed(&on_view, &mut cvae, &mut analytic);
    assert_eq!(proposers.primary.source, ProposalSource::Analytic);
    let config = PlanConfig {
        grasps: 2,
        max_samples: 48,
        ..PlanConfig::default()
    };
    let report = plan_sources(&on_view, proposers, &config, |_, _| {}).unwrap();
    // The chain has placements to spare, so the CVAE is never asked.
    assert_eq!(report.sources[0].source, ProposalSource::Analytic);
    assert!(!report.grasps.is_empty(), "{:?}", report.rejections);
    assert!(report
        .grasps
        .iter()
        .all(|g| g.source == ProposalSource::Analytic));
    assert_eq!((report.sources[1].samples, cvae.0), (0, 0));
    // Proposing enumerated the triples.
    assert!(analytic.survivors().is_some_and(|n| n > report.z_samples));
}

/// On a view the analytic proposer picks its candidates where the certificate's view checks
/// hold: the cloud's own points can sit where the observed normals spread or turn from the
/// shadow's (on the outline), and there every grasp failed `normal stability` after IK. With
/// those left out, most placements on the lying can seen end-on certify.
#[test]
fn analytic_candidates_on_a_view_pass_the_view_checks_and_certify() {
    use dexgrasp::dataset::candidates::{fitting_candidates, stable_candidates};
    let name = "005_tomato_soup_can";
    let f = view_of(name, 180.0);
    let view = f.shadow_object(name);
    let hand = HandModel::allegro_right();
    let scene = Scene::new(&hand, &view, Iso3::identity());
    let mut proposer = common::default_analytic(&scene);
    let chain = proposer.chain().clone();
    let cands = proposer.candidates().clone();
    assert!(cands.len() >= 100, "{} candidates", cands.len());
    for (p, n) in cands.points.iter().zip(&cands.normals) {
        assert!(
            chain.observed_ok(&scene, p, n),
            "candidate {p} fails the view checks"
        );
    }
    // The same farthest points before the view checks: about one in eight that are stable and
    // fit fails them (measured 26 of 218).
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    let picked = common::proposer_farthest_points(&points, &normals, &AnalyticConfig::default(), 0);
    let (sdf, pose) = (&scene.object.sdf, &scene.body_to_world);
    let stable = stable_candidates(&picked, sdf, pose, &chain.patch, 0.0).0;
    let fit = fitting_candidates(&stable, sdf, pose, chain.tip_offset, &chain.contact_patch).0;
    let failing = (0..fit.len())
        .filter(|&k| !chain.observed_ok(&scene, &fit.points[k], &fit.normals[k]))
        .count();
    assert_eq!(fit.len() - failing, cands.len());
    assert!(10 * failing >= fit.len(), "{failing} of {} fail", fit.len());
    // Measured: 4 grasps in 12 samples; without the view checks on the candidates, 3 in 24.
    let config = PlanConfig {
        grasps: 4,
        max_samples: 24,
        ..PlanConfig::default()
    };
    let report = common::analytic_run(&scene, &mut proposer, &config);
    eprintln!(
        "{name}: {} certified of {} samples; rejections {:?}",
        report.certified, report.z_samples, report.rejections
    );
    assert_eq!(report.grasps.len(), 4, "{:?}", report.rejections);
}

/// On a view the CVAE's screen passes on only the draws that pass every stage of the chain:
/// a batch of hopeless draws comes back empty (so `mixed` counts the model as dry and ends
/// the run instead of refining them), where on the whole object it is never short.
#[test]
fn the_cvae_screen_refines_only_passing_draws_on_a_view() {
    use dexgrasp::pipeline::plan_grasps::PlacementProposer;
    use dexgrasp::pipeline::proposers::{Chain, PlacementScreen, ScreenedProposer};
    let hand = HandModel::allegro_right();
    let name = "005_tomato_soup_can";
    let f = view_of(name, 90.0);
    let view = f.shadow_object(name);
    let on_view = Scene::new(&hand, &view, Iso3::identity());
    let whole = Scene::new(&hand, &f.object, f.pose);
    for (scene, expected) in [(&on_view, 0), (&whole, 8)] {
        let chain = Chain::new(
            scene,
            &CertifyOptions::default(),
            &AnalyticConfig::default(),
            0,
        );
        let mut hopeless = common::Hopeless(0);
        let mut screened =
            ScreenedProposer::new(&mut hopeless, PlacementScreen::new(scene, chain), 4);
        let batch = screened.propose(8, 1).unwrap();
        assert_eq!(batch.len(), expected);
        assert_eq!((screened.passed(), screened.drawn()), (0, Some(32)));
    }
}

/// Estimated normals (a depth camera's cloud) tilt towards the camera at grazing angles, so a
/// view built from them bounds the mean normal's turn by 4° more than one given normals.
#[test]
fn a_view_with_estimated_normals_bounds_the_mean_normals_turn_more_loosely() {
    use dexgrasp::geometry::cloud::shadow::{
        ESTIMATED_NORMAL_TURN_SLACK_DEG, MAX_OBSERVED_NORMAL_TURN_DEG,
    };
    let mut points = Vec::new();
    for i in -10..=10 {
        for j in -10..=10 {
            points.push(Point3::new(1e-3 * i as Real, 1e-3 * j as Real, 0.0));
        }
    }
    let normals = vec![Vec3::z(); points.len()];
    let eye = Point3::new(0.0, 0.0, 0.4);
    let measured = ObservedView::new(eye, points.clone(), normals.clone(), 2.5e-3).unwrap();
    let estimated = ObservedView::new(eye, points, normals, 2.5e-3)
        .unwrap()
        .with_estimated_normals();
    let limit = MAX_OBSERVED_NORMAL_TURN_DEG + ESTIMATED_NORMAL_TURN_SLACK_DEG;
    assert!((estimated.turn_limit.to_degrees() - limit).abs() < 1e-9);
    let tilted = |deg: Real| {
        let a = deg.to_radians();
        Vec3::new(a.sin(), 0.0, a.cos())
    };
    let p = Point3::origin();
    for (deg, by_measured, by_estimated) in [
        (10.0, true, true),
        (14.0, false, true),
        (17.0, false, false),
    ] {
        let n = tilted(deg);
        assert_eq!(
            measured.measure(&p, &n, 4e-3).agrees(),
            by_measured,
            "{deg}°, measured"
        );
        assert_eq!(
            estimated.measure(&p, &n, 4e-3).agrees(),
            by_estimated,
            "{deg}°, estimated"
        );
    }
}

/// Normals estimated over 16 neighbours round a rim off. On the soup can seen from 120° at 30°
/// elevation with depth alone, contacts beside the far lid's rim pass every view check on
/// them, though the true surface there turns by more than 30°; the mean of the finer normals
/// over 10 neighbours shows the rim at some of them, and the view check refuses those, while
/// it refuses none of the contacts where the true surface agrees.
#[test]
fn a_rim_the_estimated_normals_round_off_shows_in_the_finer_normals() {
    use dexgrasp::geometry::cloud::FINE_NORMAL_NEIGHBOURS;
    let f = view_from("005_tomato_soup_can", 120.0, 30.0);
    let depth_only = PointCloud::new("depth view", f.cloud.points.clone(), None);
    let object = Object::from_view(
        "depth view",
        depth_only,
        None,
        None,
        CloudSurfaceConfig::default(),
        &ShadowConfig::default(),
    )
    .unwrap();
    let view = object.observed.as_ref().unwrap();
    assert_eq!(
        view.fine_normals.as_ref().map(Vec::len),
        Some(view.points.len()),
        "estimated normals get a finer estimate over {FINE_NORMAL_NEIGHBOURS} neighbours"
    );
    let truth = ObjectSdf::new(&f.world);
    let cfg = PatchConfig::default();
    // Every observed point as a contact with the shadow's patch normal, as the certificate
    // takes it, where the shadow's patch is stable and every view check on the 16-neighbour
    // normals holds.
    let (mut rim, mut rim_refused, mut agreeing, mut agreeing_refused) = (0, 0, 0, 0);
    let mut widest_gap: Real = 0.0;
    for p in &view.points {
        let (Ok(shadow), Ok(true_patch)) = (
            patch_normal(&object.sdf, p, cfg.radius),
            patch_normal(&truth, p, cfg.radius),
        ) else {
            continue;
        };
        let n = shadow.normal;
        let seen = view.measure(p, &n, cfg.radius);
        // Every view check as it stood before the finer normals.
        let coarse = ViewContact {
            fine_turn: None,
            ..seen
        };
        if !(shadow.is_stable(&cfg) && coarse.holds(view.tolerance, cfg.max_variation)) {
            continue;
        }
        let off = true_patch.normal.angle(&n).to_degrees();
        if off > 30.0 {
            rim += 1;
            if !seen.agrees() {
                rim_refused += 1;
                widest_gap = widest_gap.max((seen.turn_limit - seen.turn).to_degrees());
            }
        } else if off < 10.0 {
            agreeing += 1;
            agreeing_refused += usize::from(!seen.agrees());
        }
    }
    assert!(
        rim > 0 && agreeing > 1000,
        "{rim} rim, {agreeing} agreeing contacts"
    );
    assert!(
        rim_refused >= 3,
        "{rim_refused} of {rim} rim contacts refused by the finer normals"
    );
    assert!(
        widest_gap > 4.0,
        "a refused rim contact turned {widest_gap:.1}° inside the bound on 16 neighbours"
    );
    assert_eq!(
        agreeing_refused, 0,
        "of {agreeing} contacts where the true surface agrees"
    );
}
