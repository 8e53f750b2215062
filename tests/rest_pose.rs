//! Rest poses of analytic shapes and of the six real YCB scans.

mod common;

use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::primitives::{box_mesh, cylinder_mesh};
use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPose, RestPoseConfig};
use dexgrasp::geometry::Mesh;
use dexgrasp::math::{Point3, Real};

/// The real scan `NAME` in its body frame (the catalogue's SDFormat visual pose).
fn body_mesh(name: &str) -> Mesh {
    let entry = catalogue::find(name).unwrap_or_else(|e| panic!("{e}"));
    entry
        .load_scan(&common::ycb_dir())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Checks what every pose set must satisfy: sorted, summing to 1, resting on z = 0.
fn check_placement(mesh: &Mesh, com: &Point3, poses: &[RestPose]) {
    assert!(!poses.is_empty());
    let total: Real = poses.iter().map(|p| p.probability).sum();
    assert!((total - 1.0).abs() < 1e-9, "probabilities sum to {total}");
    for w in poses.windows(2) {
        assert!(w[0].probability >= w[1].probability, "not sorted");
    }
    for p in poses {
        let zmin = mesh
            .vertices
            .iter()
            .map(|v| (p.body_to_world * v).z)
            .fold(Real::INFINITY, Real::min);
        assert!(zmin.abs() < 1e-9, "lowest vertex at z = {zmin}");
        let c = p.body_to_world * com;
        assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9, "COM off axis: {c}");
        assert!((c.z - p.com_height).abs() < 1e-9);
        let down = p.body_to_world.rotation * p.facet_normal_body;
        assert!((down.z + 1.0).abs() < 1e-9, "facet normal maps to {down}");
    }
}

#[test]
fn box_with_distinct_sides_rests_three_ways_largest_face_likeliest() {
    let h = [0.03, 0.05, 0.08];
    let mesh = box_mesh("box", h);
    let com = Point3::origin();
    let poses = stable_rest_poses(&mesh, &com, &RestPoseConfig::default()).unwrap();
    check_placement(&mesh, &com, &poses);
    assert_eq!(poses.len(), 3);
    // Largest face (normal along x) first: COM at the smallest half-extent.
    for (pose, want) in poses.iter().zip([h[0], h[1], h[2]]) {
        assert!((pose.com_height - want).abs() < 1e-12, "{pose:?}");
    }
    assert!(poses[0].facet_area > poses[1].facet_area);
    assert!(poses[1].facet_area > poses[2].facet_area);
}

#[test]
fn cylinder_stands_or_lies() {
    let (r, len, n) = (0.03, 0.2, 64);
    let mesh = cylinder_mesh("cyl", r, len, n);
    let com = Point3::origin();
    let poses = stable_rest_poses(&mesh, &com, &RestPoseConfig::default()).unwrap();
    check_placement(&mesh, &com, &poses);
    assert_eq!(poses.len(), 2, "{poses:#?}");
    let lying = poses.iter().find(|p| p.com_height < 0.05).unwrap();
    let standing = poses.iter().find(|p| p.com_height > 0.05).unwrap();
    // A 64-gon's sides lie at r·cos(π/64) from the axis.
    let side = r * (std::f64::consts::PI / n as Real).cos();
    assert!((lying.com_height - side).abs() < 1e-9, "{lying:?}");
    assert!((lying.com_height - r).abs() < 2e-3 * r);
    assert!((standing.com_height - 0.5 * len).abs() < 1e-12);
    // A long cylinder mostly ends up on its side.
    assert!(lying.probability > standing.probability);
}

/// Full sizes (m) of the box-like scans, from the YCB data sheet.
const BOX_SIZES: [(&str, [Real; 3]); 3] = [
    ("003_cracker_box", [0.158, 0.2074, 0.0658]),
    ("004_sugar_box", [0.0867, 0.1703, 0.0391]),
    ("009_gelatin_box", [0.0832, 0.0671, 0.024]),
];

fn scan_poses(name: &str) -> (Mesh, Point3, Vec<RestPose>) {
    let mesh = body_mesh(name);
    let com = mesh.center_of_mass();
    let t = std::time::Instant::now();
    let poses = stable_rest_poses(&mesh, &com, &RestPoseConfig::default())
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    eprintln!(
        "{name}: {} poses ({:.0} ms)",
        poses.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    for p in &poses {
        eprintln!(
            "  p = {:.4}  com height = {:.4} m  facet area = {:.5} m²  normal = [{:+.3}, {:+.3}, {:+.3}]",
            p.probability,
            p.com_height,
            p.facet_area,
            p.facet_normal_body.x,
            p.facet_normal_body.y,
            p.facet_normal_body.z
        );
    }
    check_placement(&mesh, &com, &poses);
    (mesh, com, poses)
}

#[test]
fn scanned_boxes_rest_on_their_three_sides() {
    let all: Vec<_> = BOX_SIZES
        .iter()
        .map(|(name, _)| scan_poses(name).2)
        .collect();
    for ((name, size), poses) in BOX_SIZES.iter().zip(all) {
        // The three sides carry almost all the mass; a scan's bevelled edge may add a minor
        // tilted pose.
        assert!(poses.len() >= 3, "{name}");
        let main: Real = poses[..3].iter().map(|p| p.probability).sum();
        assert!(main > 0.97, "{name}: the three sides carry only {main}");
        let mut heights: Vec<Real> = poses[..3].iter().map(|p| p.com_height).collect();
        heights.sort_by(Real::total_cmp);
        let mut half: Vec<Real> = size.iter().map(|s| 0.5 * s).collect();
        half.sort_by(Real::total_cmp);
        for (got, want) in heights.iter().zip(&half) {
            assert!(
                (got - want).abs() < 4e-3,
                "{name}: heights {heights:?}, want {half:?}"
            );
        }
        // Lying on the largest face (lowest COM) is the likeliest.
        let first = poses[0].com_height;
        assert!(
            (first - half[0]).abs() < 4e-3,
            "{name}: likeliest at {first}"
        );
    }
}

#[test]
fn scanned_soup_can_stands_or_lies() {
    let (_, _, poses) = scan_poses("005_tomato_soup_can");
    let main: Vec<&RestPose> = poses.iter().filter(|p| p.probability > 0.05).collect();
    assert_eq!(main.len(), 2, "{poses:#?}");
    let lying = main.iter().find(|p| p.com_height < 0.04).unwrap();
    let standing = main.iter().find(|p| p.com_height > 0.04).unwrap();
    assert!((lying.com_height - 0.033).abs() < 3e-3, "{lying:?}");
    assert!((standing.com_height - 0.05).abs() < 4e-3, "{standing:?}");
}

#[test]
fn other_scans_have_plausible_poses() {
    for name in ["006_mustard_bottle", "010_potted_meat_can"] {
        let (mesh, _, poses) = scan_poses(name);
        let (lo, hi) = mesh.aabb().unwrap();
        let diameter = (hi - lo).norm();
        for p in &poses {
            assert!(
                p.com_height > 0.0 && p.com_height < 0.5 * diameter,
                "{name}: {p:?}"
            );
        }
    }
}

#[test]
fn every_scan_analyses() {
    for name in common::YCB_NAMES {
        let mesh = common::ycb_scan(name);
        let com = mesh.center_of_mass();
        let raw = stable_rest_poses(&mesh, &com, &RestPoseConfig::default()).unwrap();
        check_placement(&mesh, &com, &raw);
    }
}
