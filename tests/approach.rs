//! The approach check of `certify`: the pregrasp opens each planner finger along the reverse
//! of its squeeze, by the opening asked for, and a finger that cannot open fails.

use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::approach::{check_approach, pregrasp, Approach};
use dexgrasp::grasp::certify::{certify, CertifyConfig, Check};
use dexgrasp::grasp::json::GraspRecord;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandModel, Kinematics};
use dexgrasp::math::Real;
use dexgrasp::wrench::contact::tip_contact;

mod common;
use common::{refined_ring, standing_can_pose as upright};

#[test]
fn the_pregrasp_opens_each_planner_tip_along_its_normal_against_its_squeeze() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let q = refined_ring(&model, &object, upright());
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(cert.certified, "{:?}", cert.failures);
    let approach = cert
        .approach
        .as_ref()
        .expect("a certified grasp has a pregrasp");
    let pre = &approach.pregrasp;
    assert_eq!(pre.wrist, q.wrist);

    let kin = Kinematics::new(&model, &q);
    let kin_pre = Kinematics::new(&model, pre);
    let mut moved = vec![false; model.joints.len()];
    for (i, &t) in model.planner_fingers.iter().enumerate() {
        let c = &cert.contacts[i];
        let (k, k_pre) = (
            kin.fingertip_center(&model, t),
            kin_pre.fingertip_center(&model, t),
        );
        // The finger's joints moved along −J_θᵀ f.
        let jac = kin.point_jacobian(&model, model.fingertips[t].link, &k);
        let f = cert.forces[i];
        let u: Vec<Real> = (0..model.joints.len())
            .map(|j| -jac.column(6 + j).dot(&f))
            .collect();
        let on: Vec<usize> = (0..u.len()).filter(|&j| u[j].abs() > 1e-12).collect();
        let at_limit = on.iter().any(|&j| {
            let jt = &model.joints[j];
            pre.joints[j] <= jt.lower + 1e-9 || pre.joints[j] >= jt.upper - 1e-9
        });

        // The retreat along the outward normal is the opening asked for, to the bisection's
        // resolution, unless a joint of the finger stopped at its limit: then at least the
        // smallest opening. The tip sphere is then well clear of the can.
        let retreat = (k_pre - k).dot(&c.normal);
        let name = &model.fingertips[t].finger;
        if at_limit {
            assert!(
                retreat >= cfg.approach.min_opening - 1e-4,
                "{name}: {retreat}"
            );
        } else {
            assert!(
                (retreat - cfg.approach.opening).abs() < 5e-4,
                "{name}: {retreat}"
            );
        }
        assert!((approach.opening[i] - retreat).abs() < 1e-12);
        let d = tip_contact(&object.sdf, &scene.body_to_world, &k_pre).signed_distance;
        assert!(d > model.fingertips[t].radius + 0.005, "{d}");

        // θ_pre = clamp(θ + s u/‖u‖): recover s from the joint that moved most and check
        // every joint of the finger against it.
        let nu = on.iter().map(|&j| u[j] * u[j]).sum::<Real>().sqrt();
        let free = *on
            .iter()
            .filter(|&&j| {
                let jt = &model.joints[j];
                pre.joints[j] > jt.lower + 1e-9 && pre.joints[j] < jt.upper - 1e-9
            })
            .max_by(|&&a, &&b| u[a].abs().total_cmp(&u[b].abs()))
            .expect("some joint of the finger is free");
        let s = (pre.joints[free] - q.joints[free]) * nu / u[free];
        assert!(s > 0.0, "{s}");
        for &j in &on {
            let jt = &model.joints[j];
            let expect = (q.joints[j] + s * u[j] / nu).clamp(jt.lower, jt.upper);
            assert!((pre.joints[j] - expect).abs() < 1e-9, "{}", jt.name);
        }
        for j in on {
            moved[j] = true;
        }
    }
    // No other joint moved (the ring finger stays as it is).
    for (j, m) in moved.iter().enumerate() {
        if !m {
            assert_eq!(pre.joints[j], q.joints[j], "{}", model.joints[j].name);
        }
    }
    // The JSON record carries the pregrasp by joint name.
    let record = GraspRecord::from_certificate(&scene, &q, &cert, 0.0);
    let joints = record.pregrasp_joints.expect("pregrasp_joints");
    for (jt, v) in model.joints.iter().zip(&pre.joints) {
        assert_eq!(joints.get(&jt.name), Some(*v));
    }
}

#[test]
fn a_finger_that_cannot_open_fails_the_approach() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let q = refined_ring(&model, &object, upright());

    // The same hand with the index finger unable to extend or spread away from the grasp.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/hands/allegro_right");
    let spec = std::fs::read_to_string(dir.join("hand.toml")).unwrap();
    let mut urdf = std::fs::read_to_string(dir.join("allegro_right.urdf")).unwrap();
    for (name, lower) in [
        ("joint_0", "-0.47"),
        ("joint_1", "-0.196"),
        ("joint_2", "-0.174"),
        ("joint_3", "-0.227"),
    ] {
        let j = model.joints.iter().position(|j| j.name == name).unwrap();
        let start = urdf.find(&format!("<joint name=\"{name}\"")).unwrap();
        let at = start + urdf[start..].find(&format!("lower=\"{lower}\"")).unwrap();
        let new = format!("lower=\"{}\"", q.joints[j] - 1e-12);
        urdf.replace_range(at..at + format!("lower=\"{lower}\"").len(), &new);
    }
    let start = urdf.find("<joint name=\"joint_0\"").unwrap();
    let at = start + urdf[start..].find("upper=\"0.47\"").unwrap();
    let j0 = model
        .joints
        .iter()
        .position(|j| j.name == "joint_0")
        .unwrap();
    urdf.replace_range(
        at..at + "upper=\"0.47\"".len(),
        &format!("upper=\"{}\"", q.joints[j0] + 1e-12),
    );
    let stiff = HandModel::from_strings(&urdf, "u.urdf", &spec, "h.toml").unwrap();
    let scene = Scene::new(&stiff, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(cert.fails(Check::Approach), "{:?}", cert.failures);
    let words = cert.failure_summary();
    assert!(words.contains("index tip opens only"), "{words}");
    assert!(!words.contains("thumb tip opens") && !words.contains("middle tip opens"));
    // Only the approach fails: the grasp itself is the certified one.
    assert!(
        cert.failures.iter().all(|f| f.check == Check::Approach),
        "{words}"
    );
}

/// A grasp `infer --seed 0` certified on the lying mustard bottle (real scan) before the
/// closing check, with the pregrasp it wrote: its thumb, opened along the reverse of its
/// squeeze, swept 50 mm along the curved side to retreat 15 mm along the normal, and closing
/// from there turned the bottle 69° in MuJoCo. The same grasp held from a 5 mm opening.
#[test]
fn a_tip_that_skims_the_surface_fails_the_closing_check() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("006_mustard_bottle", Some(&common::ycb_dir())).unwrap();
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/mustard_skimming_thumb.json");
    let file = dexgrasp::grasp::json::read(&path).unwrap();
    let scene = Scene::new(&model, &object, file.object.pose.to_iso().unwrap());
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    let q = file.grasps[0].to_config(&names).unwrap();
    let cfg = CertifyConfig::for_scene(&scene);
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(cert.certified, "{}", cert.failure_summary());

    // The full opening is the pregrasp the file recorded, and only its thumb fails, by closing.
    let wide = pregrasp(
        &scene,
        &q,
        &cert.contacts,
        &cert.forces,
        cfg.approach.opening,
    );
    let recorded = file.grasps[0].pregrasp_joints.as_ref().unwrap();
    for (jt, v) in model.joints.iter().zip(&wide.pregrasp.joints) {
        let r = recorded.get(&jt.name).unwrap();
        assert!((r - v).abs() < 1e-9, "{}: {r} against {v}", jt.name);
    }
    let failures = check_approach(&scene, &q, &wide, &cfg.approach, cfg.clearance_tol);
    assert_eq!(failures.len(), 1, "{failures:?}");
    assert_eq!(failures[0].check, Check::Approach);
    let words = &failures[0].message;
    assert!(
        words.starts_with("closing") && words.contains("thumb tip"),
        "{words}"
    );

    // The certificate falls back to the smallest opening, which closes in on every contact.
    let used = cert.approach.as_ref().unwrap();
    for &o in &used.opening {
        assert!(o >= cfg.approach.min_opening - 1e-4 && o < cfg.approach.opening - 1e-3);
    }
    assert!(check_approach(&scene, &q, used, &cfg.approach, cfg.clearance_tol).is_empty());
    let kin = Kinematics::new(&model, &q);
    let kin_pre = Kinematics::new(&model, &used.pregrasp);
    for &t in &model.planner_fingers {
        let d = |k: &Kinematics| {
            let c = k.fingertip_center(&model, t);
            tip_contact(&object.sdf, &scene.body_to_world, &c).signed_distance
        };
        assert!(d(&kin_pre) - d(&kin) >= cfg.approach.min_closing_gap);
    }
}

/// A pregrasp that leaves the tips where the grasp has them closes in on nothing: every
/// planner tip fails the closing check at the start of the path, by 0 mm against the gap.
#[test]
fn a_pregrasp_at_the_grasp_fails_the_closing_check_for_every_tip() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let q = refined_ring(&model, &object, upright());
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let shut = Approach {
        pregrasp: q.clone(),
        opening: vec![cfg.approach.min_opening; model.planner_fingers.len()],
    };
    let closing: Vec<String> = check_approach(&scene, &q, &shut, &cfg.approach, cfg.clearance_tol)
        .into_iter()
        .map(|f| f.message)
        .filter(|m| m.starts_with("closing"))
        .collect();
    assert_eq!(closing.len(), 3, "{closing:?}");
    for (m, finger) in closing.iter().zip(["thumb", "index", "middle"]) {
        assert!(
            m.contains(&format!("0 % of the way: the {finger} tip is 0.0 mm")),
            "{m}"
        );
    }
}
