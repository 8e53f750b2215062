//! Hand model, forward kinematics and Jacobians against the Drake URDF, the reference values
//! of `shared/assets/README.md`, and central differences.

mod common;

use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real, Vec3};

fn in_root(model: &HandModel, joints: &[(&str, Real)], tip: &str) -> Point3 {
    let mut q = HandConfig {
        wrist: Iso3::identity(),
        joints: vec![0.0; model.joints.len()],
    };
    for (name, v) in joints {
        q.joints[model.joint_index(name).unwrap()] = *v;
    }
    let kin = Kinematics::new(model, &q);
    let t = model
        .fingertips
        .iter()
        .position(|t| model.links[t.link].name == tip)
        .unwrap();
    kin.fingertip_center(model, t)
}

fn assert_close(a: &Point3, b: [Real; 3], tol: Real) {
    let d = (a - Point3::from(b)).norm();
    assert!(d < tol, "{a:?} vs {b:?}: {d}");
}

#[test]
fn builtin_allegro_matches_reference_tip_positions() {
    let m = HandModel::allegro_right();
    assert_eq!(m.dof(), 22);
    assert_eq!(m.root_link(), "hand_root");
    let names: Vec<String> = m.joints.iter().map(|j| j.name.clone()).collect();
    let want: Vec<String> = (0..16).map(|i| format!("joint_{i}")).collect();
    assert_eq!(names, want, "q keeps the URDF joint order");
    // Reference values are given to 0.01 mm.
    assert_close(
        &in_root(&m, &[], "link_3_tip"),
        [0.0, 0.05531, 0.22844],
        1e-5,
    );
    assert_close(&in_root(&m, &[], "link_7_tip"), [0.0, 0.0, 0.2312], 1e-5);
    assert_close(
        &in_root(&m, &[], "link_11_tip"),
        [0.0, -0.05531, 0.22844],
        1e-5,
    );
    assert_close(
        &in_root(&m, &[("joint_12", 0.263)], "link_15_tip"),
        [0.02596, 0.16123, 0.0095],
        1e-5,
    );
    let fingers: Vec<&str> = m.planner_tips().map(|t| t.finger.as_str()).collect();
    assert_eq!(fingers, ["thumb", "index", "middle"]);
    assert!(m.planner_tips().all(|t| t.radius == 0.012));
    // The ring finger is held, the thumb's rotation has lower limit 0.263.
    let held: Vec<&str> = m
        .held_joints
        .iter()
        .map(|(j, _)| m.joints[*j].name.as_str())
        .collect();
    assert_eq!(held, ["joint_8", "joint_9", "joint_10", "joint_11"]);
    let j12 = &m.joints[m.joint_index("joint_12").unwrap()];
    assert_eq!((j12.lower, j12.upper), (0.263, 1.396));
}

#[test]
fn drake_urdf_gives_the_same_kinematics_as_the_builtin_model() {
    let builtin = HandModel::allegro_right();
    let spec = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/hands/allegro_right/hand.toml"),
    )
    .unwrap();
    let urdf_path = common::allegro_urdf();
    let drake = HandModel::from_strings(
        &std::fs::read_to_string(&urdf_path).unwrap(),
        &urdf_path.display().to_string(),
        &spec,
        "hand.toml",
    )
    .unwrap();
    assert_eq!(drake.joints.len(), 16);
    for j in &builtin.joints {
        let d = &drake.joints[drake.joint_index(&j.name).unwrap()];
        assert_eq!(
            (j.lower, j.upper),
            (d.lower, d.upper),
            "limits of {}",
            j.name
        );
    }
    // Random configurations in the limits, with a non-trivial wrist pose.
    let mut s = 0.123_f64;
    let mut rnd = || {
        s = (s * 997.0 + 0.31).fract();
        s
    };
    for _ in 0..50 {
        let wrist = Iso3::new(
            Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd()),
            Vec3::new(rnd() * 3.0 - 1.5, rnd() * 3.0 - 1.5, rnd() * 3.0 - 1.5),
        );
        let joints: Vec<Real> = builtin
            .joints
            .iter()
            .map(|j| j.lower + rnd() * (j.upper - j.lower))
            .collect();
        let qb = HandConfig {
            wrist,
            joints: joints.clone(),
        };
        let mut qd = HandConfig {
            wrist,
            joints: vec![0.0; 16],
        };
        for (j, v) in builtin.joints.iter().zip(&joints) {
            qd.joints[drake.joint_index(&j.name).unwrap()] = *v;
        }
        let (kb, kd) = (Kinematics::new(&builtin, &qb), Kinematics::new(&drake, &qd));
        for (l, link) in builtin.links.iter().enumerate() {
            let ld = drake
                .link_index(&link.name)
                .unwrap_or_else(|| panic!("{} missing", link.name));
            let (a, b) = (kb.link_pose(l), kd.link_pose(ld));
            assert!(
                (a.translation.vector - b.translation.vector).norm() < 1e-12,
                "{}",
                link.name
            );
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12, "{}", link.name);
            // Same collision geometry, in the same place.
            assert_eq!(
                link.collision.len(),
                drake.links[ld].collision.len(),
                "{}",
                link.name
            );
            for (ca, cb) in link.collision.iter().zip(&drake.links[ld].collision) {
                assert_eq!(ca.geometry, cb.geometry, "{}", link.name);
                assert!(
                    (ca.origin.translation.vector - cb.origin.translation.vector).norm() < 1e-12
                );
            }
        }
    }
}

/// Central differences of x(q ⊕ h eᵢ) against the analytic point Jacobian.
#[test]
fn point_and_angular_jacobians_match_central_differences() {
    let m = HandModel::allegro_right();
    let base = HandConfig {
        wrist: Iso3::new(Vec3::new(0.05, -0.1, 0.2), Vec3::new(0.7, -0.4, 1.9)),
        joints: m
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| j.lower + (0.2 + 0.04 * i as Real) * (j.upper - j.lower))
            .collect(),
    };
    let kin = Kinematics::new(&m, &base);
    let h = 1e-6;
    for (l, link) in m.links.iter().enumerate() {
        // A point fixed on the link, off its origin.
        let local = Point3::new(0.011, -0.007, 0.019);
        let x = kin.link_pose(l) * local;
        let jac = kin.point_jacobian(&m, l, &x);
        let ang = kin.angular_jacobian(&m, l);
        for i in 0..m.dof() {
            let mut d = vec![0.0; m.dof()];
            d[i] = h;
            let kp = Kinematics::new(&m, &base.retract(&d));
            d[i] = -h;
            let km = Kinematics::new(&m, &base.retract(&d));
            let fd = (kp.link_pose(l) * local - km.link_pose(l) * local) / (2.0 * h);
            let col = jac.column(i);
            let err = (fd - col).norm();
            assert!(
                err <= 1e-6 * fd.norm().max(col.norm()).max(1e-3),
                "{} column {i}: {err}",
                link.name
            );
            let rp = kp.link_pose(l).rotation;
            let rm = km.link_pose(l).rotation;
            let fd_w = (rp * rm.inverse()).scaled_axis() / (2.0 * h);
            let err = (fd_w - ang.column(i)).norm();
            assert!(
                err <= 1e-6 * fd_w.norm().max(1e-3),
                "{} angular column {i}: {err}",
                link.name
            );
        }
    }
}

#[test]
fn bad_urdf_and_spec_get_errors_that_name_the_problem() {
    let spec = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/hands/allegro_right/hand.toml"),
    )
    .unwrap();
    let urdf = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("data/hands/allegro_right/allegro_right.urdf"),
    )
    .unwrap();
    let err = |u: &str, s: &str| {
        HandModel::from_strings(u, "u.urdf", s, "h.toml")
            .unwrap_err()
            .to_string()
    };

    assert!(err("<robot name=\"x\"><link", &spec).contains("malformed URDF"));
    assert!(err(&urdf, "name = ").contains("malformed fingertip spec"));
    let e = err(&urdf, &spec.replace("link_15_tip", "link_99_tip"));
    assert!(
        e.contains("fingertips[0].link") && e.contains("link_99_tip"),
        "{e}"
    );
    let e = err(
        &urdf,
        &spec.replacen("radius = 0.012\n", "radius = 12.0\n", 1),
    );
    assert!(e.contains("radius") && e.contains("metres"), "{e}");
    let e = err(
        &urdf,
        &spec.replace("root_link = \"hand_root\"", "root_link = \"wrist\""),
    );
    assert!(e.contains("root link `wrist`"), "{e}");
    let e = err(&urdf.replace("lower=\"0.263\"", "lower=\"nan\""), &spec);
    assert!(e.contains("joint_12") && e.contains("limit"), "{e}");
    let e = err(
        &urdf.replace("<child link=\"link_1\"/>", "<child link=\"link_0\"/>"),
        &spec,
    );
    assert!(
        e.contains("two parent joints") || e.contains("link_1"),
        "{e}"
    );
    let e = err(&urdf, &spec.replace("joint_8 = 0.0", "joint_8 = 3.0"));
    assert!(
        e.contains("held_joints.joint_8") && e.contains("outside"),
        "{e}"
    );
    let e = err(
        &urdf,
        &spec.replace(
            "planner_fingers = [\"thumb\", \"index\", \"middle\"]",
            "planner_fingers = [\"thumb\", \"index\"]",
        ),
    );
    assert!(e.contains("exactly 3"), "{e}");
}
