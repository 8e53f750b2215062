//! URDF robustness: non-finite numbers are errors that name the joint or link and the field,
//! and mesh collision elements are loaded as convex hulls and checked like any other shape.

mod common;

use common::sphere_points;
use dexgrasp::geometry::field::SphereField;
use dexgrasp::hand::collision::{ClearanceConfig, HandCollider, ObjectCollider, Obstacle};
use dexgrasp::hand::model::CollisionGeometry;
use dexgrasp::hand::{HandConfig, HandError, HandModel, Kinematics};
use dexgrasp::math::{iso_to_parry, to_glam, Iso3, Point3, Real, Vec3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, ConvexPolyhedron};
use std::path::{Path, PathBuf};

const URDF: &str = include_str!("../data/hands/allegro_right/allegro_right.urdf");
const SPEC: &str = include_str!("../data/hands/allegro_right/hand.toml");

fn load(urdf: &str) -> Result<HandModel, HandError> {
    HandModel::from_strings(urdf, "test.urdf", SPEC, "hand.toml")
}

fn invalid(e: HandError) -> (String, String) {
    match e {
        HandError::Invalid { field, message, .. } => (field, message),
        other => panic!("expected HandError::Invalid, got {other:?}"),
    }
}

#[test]
fn non_finite_numbers_are_rejected_naming_the_element() {
    let joint_origin = r#"<origin xyz="0 0.0435 -0.001542" rpy="-0.08726646255 0 0"/>"#;
    assert!(URDF.contains(joint_origin));
    let cases = [
        (
            joint_origin,
            r#"<origin xyz="0 0.0435 -0.001542" rpy="nan 0 0"/>"#,
            "joint joint_0 <origin>",
            "rpy",
        ),
        (
            joint_origin,
            r#"<origin xyz="inf 0.0435 -0.001542" rpy="0 0 0"/>"#,
            "joint joint_0 <origin>",
            "xyz",
        ),
        (
            r#"<origin xyz="-0.0093 0 -0.0475" rpy="0 0 0"/>"#,
            r#"<origin xyz="-0.0093 0 -0.0475" rpy="0 NaN 0"/>"#,
            "link palm_link <collision> <origin>",
            "rpy",
        ),
        (
            r#"<limit lower="-0.47" upper="0.47""#,
            r#"<limit lower="nan" upper="0.47""#,
            "joint joint_0 <limit>",
            "lower",
        ),
        (
            r#"<axis xyz="0 0 1"/><limit lower="-0.47" upper="0.47""#,
            r#"<axis xyz="0 0 0"/><limit lower="-0.47" upper="0.47""#,
            "joint joint_0 <axis>",
            "zero",
        ),
        (
            r#"<axis xyz="0 0 1"/><limit lower="-0.47" upper="0.47""#,
            r#"<axis xyz="0 nan 1"/><limit lower="-0.47" upper="0.47""#,
            "joint joint_0 <axis>",
            "non-finite",
        ),
        (
            r#"<box size="0.0408 0.1130 0.095"/>"#,
            r#"<box size="0.0408 nan 0.095"/>"#,
            "link palm_link <collision>",
            "finite",
        ), // A size in millimetres: the clearance probes would never finish.
        (
            r#"<box size="0.0408 0.1130 0.095"/>"#,
            r#"<box size="40.8 113.0 95.0"/>"#,
            "link palm_link <collision>",
            "millimetres",
        ),
        (
            r#"<box size="0.0408 0.1130 0.095"/>"#,
            r#"<box size="0.0408 1e308 0.095"/>"#,
            "link palm_link <collision>",
            "metres",
        ),
    ];
    for (from, to, field, word) in cases {
        let text = URDF.replacen(from, to, 1);
        assert_ne!(text, URDF, "{from}");
        let (f, m) = invalid(load(&text).expect_err(to));
        assert_eq!(f, field, "{to}: {m}");
        assert!(m.contains(word), "{to}: {m}");
    }
    assert!(load(URDF).is_ok());
}

/// A folder with the Allegro URDF whose root link carries a mesh collision element.
fn mesh_hand(dir: &Path, mesh: &str, scale: &str) -> PathBuf {
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    // An octahedron with one interior vertex (dropped by the hull) and one unused.
    let obj = "v 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\nv 0.1 0.1 0.1\n\
               f 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\nf 3 1 6\nf 2 3 6\nf 4 2 6\nf 1 4 6\n";
    std::fs::write(dir.join("meshes/octa.obj"), obj).unwrap();
    let urdf = URDF.replacen(
        r#"<link name="hand_root"/>"#,
        &format!(
            r#"<link name="hand_root"><collision><origin xyz="0 0 -0.02" rpy="0 0 0.3"/><geometry><mesh filename="{mesh}" scale="{scale}"/></geometry></collision></link>"#
        ),
        1,
    );
    assert_ne!(urdf, URDF);
    let path = dir.join("hand.urdf");
    std::fs::write(&path, urdf).unwrap();
    std::fs::write(dir.join("hand.toml"), SPEC).unwrap();
    path
}

#[test]
fn a_mesh_collision_is_its_convex_hull_and_its_overlap_is_reported() {
    let dir = std::env::temp_dir().join(format!("dexgrasp-mesh-hand-{}", std::process::id()));
    let urdf = mesh_hand(&dir, "meshes/octa.obj", "0.02 0.03 0.04");
    let model = HandModel::from_files(&urdf, &dir.join("hand.toml")).unwrap();
    let allegro = HandModel::allegro_right();
    assert_eq!(model.convex_hulls.len(), 1);
    let hull = &model.convex_hulls[0];
    assert_eq!(
        hull.vertices.len(),
        6,
        "the interior vertex is not on the hull"
    );
    let zmin = hull
        .vertices
        .iter()
        .map(|v| v.z)
        .fold(Real::INFINITY, Real::min);
    assert!((zmin + 0.04).abs() < 1e-15, "scale z honoured: {zmin}");

    let collider = HandCollider::new(&model, ClearanceConfig::default());
    assert_eq!(
        collider.shapes.len(),
        HandCollider::new(&allegro, ClearanceConfig::default())
            .shapes
            .len()
            + 1
    );
    let s = collider
        .shapes
        .iter()
        .position(|sh| matches!(sh.geometry, CollisionGeometry::Convex { .. }))
        .unwrap();
    let wrist = Iso3::new(Vec3::new(0.0, 0.0, 0.1), Vec3::new(0.0, 0.1, 0.0));
    let q = HandConfig::neutral(&model, wrist);
    let kin = Kinematics::new(&model, &q);
    let pose = collider.shape_pose(&kin, s);
    let reference =
        ConvexPolyhedron::from_convex_hull(&hull.vertices.iter().map(to_glam).collect::<Vec<_>>())
            .unwrap();

    // Table: the lowest hull vertex, exactly.
    let t = collider.table_clearance(&model, &kin, s);
    assert_eq!(t.obstacle, Obstacle::Table);
    let lowest = hull
        .vertices
        .iter()
        .map(|v| (pose * v).z)
        .fold(Real::INFINITY, Real::min);
    assert!((t.distance - lowest).abs() < 1e-12);

    // Object: a ball swept through the hull, against parry's exact convex-vs-ball distance.
    let (mut overlapping, mut apart) = (0, 0);
    for shift in [-0.03, -0.02, -0.01, 0.0, 0.01, 0.02] {
        let center = pose * Point3::new(0.045 + shift, 0.0, 0.0);
        let ball = SphereField {
            center,
            radius: 0.03,
        };
        let samples = sphere_points(&center, 0.03, 0.0015);
        let obj = ObjectCollider::new(&ball, Iso3::identity(), &samples);
        let c = collider.object_clearance(&model, &kin, &obj, s).unwrap();
        let want = query::contact(
            &iso_to_parry(&pose),
            &reference,
            &iso_to_parry(&Iso3::translation(center.x, center.y, center.z)),
            &Ball::new(0.03),
            1.0,
        )
        .unwrap()
        .unwrap()
        .dist;
        let tol = if want >= 0.0 {
            5e-4
        } else {
            0.5 * want.abs() + 5e-4
        };
        assert!(
            (c.distance - want).abs() < tol,
            "shift {shift}: {} vs {want}",
            c.distance
        );
        assert!((c.distance < 0.0) == (want < 0.0), "shift {shift}");
        if want < -1e-3 {
            overlapping += 1;
        } else if want > 1e-3 {
            apart += 1;
        }
    }
    assert!(overlapping >= 2 && apart >= 1, "{overlapping} {apart}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_or_flat_mesh_is_an_error_naming_link_and_file() {
    let dir = std::env::temp_dir().join(format!("dexgrasp-mesh-bad-{}", std::process::id()));
    for (mesh, scale, word) in [
        ("meshes/none.obj", "1 1 1", "none.obj"),
        ("meshes/octa.obj", "1 0 1", "scale"),
        ("meshes/octa.obj", "1 nan 1", "scale"),
        ("package://nopkg/octa.obj", "1 1 1", "package"),
    ] {
        let urdf = mesh_hand(&dir, mesh, scale);
        let e = HandModel::from_files(&urdf, &dir.join("hand.toml")).unwrap_err();
        let (field, message) = invalid(e);
        assert_eq!(field, "link hand_root <collision> <mesh>", "{message}");
        assert!(message.contains(word), "{mesh} {scale}: {message}");
    }
    // `package://` resolves in the nearest folder named after the package.
    let pkg = dir.join("mypkg");
    let urdf = mesh_hand(&pkg, "package://mypkg/meshes/octa.obj", "0.01 0.01 0.01");
    assert!(HandModel::from_files(&urdf, &pkg.join("hand.toml")).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}
