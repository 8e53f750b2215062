//! `certify(q)`: each check on configurations built here, without the optimiser, on the
//! built-in soup can standing on the table.

use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig, Check, Failure};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real, UnitQuat, Vec3};
use dexgrasp::wrench::contact::tip_contact;
use nalgebra::{DMatrix, DVector};

mod common;
use common::{refined_ring, standing_can_pose as upright, CAN_HALF_LENGTH};

/// The built-in can's radius, metres.
const CAN_RADIUS: Real = 0.03185 + 0.001;
/// The target tip-centre signed distance, inside the default band [7.2, 10.8] mm.
const TARGET_D: Real = 0.009;

fn can() -> Object {
    Object::from_catalogue("005_tomato_soup_can", None).unwrap()
}

/// Tip-centre targets at `TARGET_D` outside the can at mid-height, at the given angles
/// (thumb, index, middle), radians about the can's axis.
fn targets(angles: [Real; 3]) -> Vec<Point3> {
    angles
        .iter()
        .map(|a| {
            let r = CAN_RADIUS + TARGET_D;
            Point3::new(r * a.cos(), r * a.sin(), CAN_HALF_LENGTH)
        })
        .collect()
}

/// Damped Gauss–Newton on the planner tip centres only (wrist and free joints; held joints
/// stay put; joints clamped into their limits). Returns the configuration and the largest
/// tip error.
fn reach(model: &HandModel, seed: HandConfig, targets: &[Point3]) -> (HandConfig, Real) {
    let held: Vec<usize> = model.held_joints.iter().map(|&(j, _)| j).collect();
    let mut q = seed;
    let err = |q: &HandConfig| {
        let kin = Kinematics::new(model, q);
        kin.planner_tip_centers(model)
            .iter()
            .zip(targets)
            .map(|(k, t)| (k - t).norm())
            .fold(0.0, Real::max)
    };
    let mut lambda = 1e-3;
    for _ in 0..300 {
        let kin = Kinematics::new(model, &q);
        let n = model.dof();
        let mut jac = DMatrix::zeros(3 * targets.len(), n);
        let mut res = DVector::zeros(3 * targets.len());
        for (i, (&t, target)) in model.planner_fingers.iter().zip(targets).enumerate() {
            let k = kin.fingertip_center(model, t);
            let jk = kin.point_jacobian(model, model.fingertips[t].link, &k);
            for c in 0..n {
                if c >= 6 && held.contains(&(c - 6)) {
                    continue;
                }
                for r in 0..3 {
                    jac[(3 * i + r, c)] = jk[(r, c)];
                }
            }
            for r in 0..3 {
                res[3 * i + r] = k[r] - target[r];
            }
        }
        let a = jac.transpose() * &jac + DMatrix::identity(n, n) * lambda;
        let Some(step) = a.lu().solve(&(-(jac.transpose() * &res))) else {
            break;
        };
        let mut next = q.retract(step.as_slice());
        next.clamp_to_limits(model);
        if err(&next) < err(&q) {
            q = next;
            lambda = (lambda * 0.3).max(1e-9);
        } else {
            lambda *= 10.0;
        }
        if err(&q) < 1e-7 {
            break;
        }
    }
    let e = err(&q);
    (q, e)
}

/// The best of several wrist seeds around the can for `targets`.
fn solve(model: &HandModel, targets: &[Point3]) -> (HandConfig, Real) {
    let center = Point3::new(0.0, 0.0, CAN_HALF_LENGTH);
    let mut best: Option<(HandConfig, Real)> = None;
    for yaw in 0..6 {
        for tilt in [-1.2, 0.0, 1.2] {
            let rot = UnitQuat::from_scaled_axis(Vec3::z() * (yaw as Real * 1.047))
                * UnitQuat::from_scaled_axis(Vec3::y() * tilt);
            let wrist = Iso3::from_parts(
                (center.coords - rot * Vec3::new(0.09, 0.04, 0.12)).into(),
                rot,
            );
            let mut seed = HandConfig::neutral(model, wrist);
            for (n, v) in [
                ("joint_1", 0.5),
                ("joint_5", 0.5),
                ("joint_12", 1.0),
                ("joint_13", 0.5),
            ] {
                seed.joints[model.joint_index(n).unwrap()] = v;
            }
            let (q, e) = reach(model, seed, targets);
            if best.as_ref().is_none_or(|b| e < b.1) {
                best = Some((q, e));
            }
        }
    }
    best.unwrap()
}

fn has(failures: &[Failure], words: &[&str]) -> bool {
    failures
        .iter()
        .map(|f| f.to_string())
        .any(|f| words.iter().all(|w| f.contains(w)))
}

#[test]
fn tips_placed_in_the_band_pass_it_and_report_the_recomputed_distances() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    assert!((cfg.d_min - 0.0072).abs() < 1e-12 && (cfg.d_max - 0.0108).abs() < 1e-12);
    let deg = std::f64::consts::PI / 180.0;
    let mut found = None;
    for angles in [
        [180.0, 60.0, -60.0],
        [180.0, -60.0, 60.0],
        [0.0, 120.0, -120.0],
    ] {
        let t = targets(angles.map(|a: Real| a * deg));
        let (q, e) = solve(&model, &t);
        if e < 2e-4 {
            found = Some(q);
            break;
        }
    }
    let q = found.expect("no configuration reaches the three targets");
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(
        !has(&cert.failures, &["signed distance"]),
        "{:?}",
        cert.failures
    );
    let kin = Kinematics::new(&model, &q);
    for (i, k) in kin.planner_tip_centers(&model).iter().enumerate() {
        let d = tip_contact(&object.sdf, &scene.body_to_world, k).signed_distance;
        assert!((cert.metrics.tip_signed_distances[i] - d).abs() < 1e-4);
        assert!((d - TARGET_D).abs() < 1e-3, "tip {i}: {d}");
        assert!((cert.tip_centers[i] - k).norm() < 1e-12);
    }
    // Three horizontal contacts 120° apart at the height of the centre of mass close the
    // wrench space: the QP's J and ratios are far inside their bounds.
    assert!(!has(&cert.failures, &["wrench"]), "{:?}", cert.failures);
    assert!(cert.metrics.wrench_residual <= 1e-7);
    assert!(
        cert.metrics.force_ratio <= 0.01 && cert.metrics.torque_ratio <= 0.01,
        "{:?} {:?} {:#?}",
        cert.metrics,
        cert.forces,
        cert.failures
    );
    for (f, c) in cert.forces.iter().zip(&cert.contacts) {
        assert!(f.dot(&c.normal) < 0.0);
    }
    // The same three contacts are an analytic case of the margin: three equal horizontal
    // pushes 120° apart through the centre of mass resist at most μ per newton of grip
    // vertically (friction alone), more in the plane, so the margin is μ = 0.3; and the
    // squeeze is three pure pushes of grip/3.
    assert!(
        (cert.metrics.disturbance_margin - cfg.wrench.mu).abs() < 0.01,
        "{}",
        cert.metrics.disturbance_margin
    );
    for (f, c) in cert.forces.iter().zip(&cert.contacts) {
        assert!(
            (-f.dot(&c.normal) - cfg.grip_force / 3.0).abs() < 0.05,
            "{f}"
        );
        assert!((f - c.normal * c.normal.dot(f)).norm() < 0.05, "{f}");
    }
    // The configuration comes from tip targets alone: the links may enter the can, but
    // nothing about the contacts fails.
    for check in [
        Check::Band,
        Check::NormalStability,
        Check::Wrench,
        Check::Margin,
    ] {
        assert!(!cert.fails(check), "{check}: {:?}", cert.failures);
    }
}

#[test]
fn tips_on_one_side_fail_the_wrench_check() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let deg = std::f64::consts::PI / 180.0;
    let (q, e) = solve(&model, &targets([-20.0 * deg, 20.0 * deg, 0.0]));
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(!cert.certified);
    assert!(
        has(&cert.failures, &["wrench", "J = "]),
        "err {e}: {:?}",
        cert.failures
    );
    assert!(
        has(&cert.failures, &["wrench", "ratio"]),
        "{:?}",
        cert.failures
    );
    assert!(cert.fails(Check::Margin), "{:?}", cert.failures);
    let margin = cert.metrics.disturbance_margin;
    assert!(margin.is_nan() || margin < cfg.min_margin, "{margin}");
}

#[test]
fn a_far_hand_fails_the_band_for_each_finger() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let q = HandConfig::neutral(&model, Iso3::translation(0.0, 0.0, 1.0));
    let cert = certify(&scene, &q, &CertifyConfig::for_scene(&scene)).unwrap();
    assert!(!cert.certified);
    for finger in ["thumb", "index", "middle"] {
        assert!(
            has(
                &cert.failures,
                &[finger, "signed distance", "outside [7.20, 10.80] mm"]
            ),
            "{finger}: {:?}",
            cert.failures
        );
    }
    assert!(cert.metrics.min_link_clearance > 0.5);
}

#[test]
fn a_hand_inside_the_object_fails_a_clearance_naming_the_link() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let q = HandConfig::neutral(&model, Iso3::translation(0.0, 0.0, 0.02));
    let cert = certify(&scene, &q, &CertifyConfig::for_scene(&scene)).unwrap();
    assert!(!cert.certified);
    assert!(
        has(
            &cert.failures,
            &["link hand_root", "clearance to the object"]
        ) || has(&cert.failures, &["link link_", "clearance to the object"]),
        "{:?}",
        cert.failures
    );
    assert!(cert.metrics.min_link_clearance < -0.005);
}

#[test]
fn a_hand_below_the_table_fails_the_table_clearance() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let q = HandConfig::neutral(&model, Iso3::translation(0.3, 0.0, -0.05));
    let cert = certify(&scene, &q, &CertifyConfig::for_scene(&scene)).unwrap();
    assert!(
        has(&cert.failures, &["clearance to the table"]),
        "{:?}",
        cert.failures
    );
}

#[test]
fn joint_limit_and_held_joint_violations_name_the_joint() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let mut q = HandConfig::neutral(&model, Iso3::translation(0.0, 0.0, 1.0));
    let base = certify(&scene, &q, &cfg).unwrap();
    assert!(!has(&base.failures, &["joint"]), "{:?}", base.failures);

    q.joints[model.joint_index("joint_12").unwrap()] = 0.2;
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(
        has(&cert.failures, &["joint joint_12", "outside its limits"]),
        "{:?}",
        cert.failures
    );

    let (held, value) = model.held_joints[0];
    q.joints[held] = value + 0.1;
    let cert = certify(&scene, &q, &cfg).unwrap();
    let name = &model.joints[held].name;
    assert!(
        has(&cert.failures, &["held joint", name.as_str()]),
        "{:?}",
        cert.failures
    );
}

#[test]
fn a_non_finite_configuration_is_an_error() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let mut q = HandConfig::neutral(&model, Iso3::identity());
    q.joints[3] = Real::NAN;
    assert!(certify(&scene, &q, &cfg).is_err());
    let mut q = HandConfig::neutral(&model, Iso3::identity());
    q.wrist.translation.vector.x = Real::INFINITY;
    assert!(certify(&scene, &q, &cfg).is_err());
    let mut q = HandConfig::neutral(&model, Iso3::identity());
    q.joints.pop();
    assert!(certify(&scene, &q, &cfg).is_err());
}

/// Self-collision: the hand at rest has no overlapping pair; the index and middle fingers
/// spread towards each other (abduction at the limits, tips closest) overlap, and the
/// certificate names two of their links.
#[test]
fn fingers_spread_into_each_other_fail_self_collision() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let far = Iso3::translation(0.0, 0.0, 1.0);
    let rest = certify(&scene, &HandConfig::neutral(&model, far), &cfg).unwrap();
    assert!(!rest.fails(Check::SelfCollision), "{:?}", rest.failures);
    assert!(rest.metrics.min_self_clearance > 0.005);
    let (j0, j4) = (
        model.joint_index("joint_0").unwrap(),
        model.joint_index("joint_4").unwrap(),
    );
    let tip_gap = |q: &HandConfig| {
        let k = Kinematics::new(&model, q).planner_tip_centers(&model);
        (k[1] - k[2]).norm()
    };
    let mut spread = Vec::new();
    for (a, b) in [(0, 1), (1, 0)] {
        let mut q = HandConfig::neutral(&model, far);
        let lim = |j: usize, upper: usize| {
            let jt = &model.joints[j];
            if upper == 1 {
                jt.upper
            } else {
                jt.lower
            }
        };
        q.joints[j0] = lim(j0, a);
        q.joints[j4] = lim(j4, b);
        for n in ["joint_1", "joint_5"] {
            q.joints[model.joint_index(n).unwrap()] = 0.6;
        }
        spread.push(q);
    }
    spread.sort_by(|a, b| tip_gap(a).total_cmp(&tip_gap(b)));
    let cert = certify(&scene, &spread[0], &cfg).unwrap();
    assert!(cert.fails(Check::SelfCollision), "{:?}", cert.failures);
    assert!(cert.metrics.min_self_clearance < -0.001);
    assert!(has(
        &cert.failures,
        &["self-collision", "link_", "overlap by"]
    ));
}

/// Normal stability: a thumb placed on the can's top rim (faces at 90° within its 4 mm
/// patch) fails it, naming the thumb; the same thumb on the can's side passes.
#[test]
fn a_contact_on_the_rim_fails_normal_stability() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let deg = std::f64::consts::PI / 180.0;
    let mut t = targets([180.0 * deg, 60.0 * deg, -60.0 * deg]);
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let top = 2.0 * CAN_HALF_LENGTH - 0.001;
    t[0] = Point3::new(-(CAN_RADIUS + TARGET_D * s), 0.0, top + TARGET_D * s);
    let (q, e) = solve(&model, &t);
    assert!(e < 2e-3, "the rim target is not reached: {e}");
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(
        has(&cert.failures, &["normal stability", "thumb", "varies by"]),
        "{:?}",
        cert.failures
    );
    assert!(cert.metrics.normal_variation[0] > cfg.patch.max_variation);
    assert!(cert.metrics.normal_variation[1] < cfg.patch.max_variation);
}

/// The pad check: at a refined, certified configuration on the can the Allegro pads pass;
/// with the index pad swollen to r = 16 mm (the spec's `pad` alone changed) the same
/// configuration presses it deeper than the sphere's band allows, and the failure names the
/// index finger.
#[test]
fn a_pad_pressed_deeper_than_the_band_fails_object_clearance() {
    let model = HandModel::allegro_right();
    let object = can();
    let scene = Scene::new(&model, &object, upright());
    let cfg = CertifyConfig::for_scene(&scene);
    let q = refined_ring(&model, &object, upright());
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(cert.certified, "{:?}", cert.failures);

    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/hands/allegro_right");
    let spec = std::fs::read_to_string(dir.join("hand.toml")).unwrap();
    let urdf = std::fs::read_to_string(dir.join("allegro_right.urdf")).unwrap();
    let index_pad = "link = \"link_3_tip\"\nradius = 0.012\npad = { radius = 0.012,";
    assert!(spec.contains(index_pad));
    let swollen = spec.replace(
        index_pad,
        "link = \"link_3_tip\"\nradius = 0.012\npad = { radius = 0.016,",
    );
    let fat = HandModel::from_strings(&urdf, "u.urdf", &swollen, "h.toml").unwrap();
    let scene = Scene::new(&fat, &object, upright());
    let cert = certify(&scene, &q, &cfg).unwrap();
    assert!(
        has(&cert.failures, &["object clearance", "index pad pressed"]),
        "{:?}",
        cert.failures
    );
    assert!(!has(&cert.failures, &["thumb pad"]) && !has(&cert.failures, &["middle pad"]));
}

/// A sample counted on some checks only (one IK rejects) counts as evaluated on those alone:
/// a check every evaluated sample failed is never met, whatever the other samples did.
#[test]
fn checks_never_met_are_those_every_evaluated_sample_failed() {
    use dexgrasp::grasp::certify::CheckCounts;
    let ik = [Check::Band, Check::ObjectClearance, Check::TableClearance];
    let mut counts = CheckCounts::default();
    counts.add_checks(&ik, |c| c == Check::Band);
    counts.add_checks(&ik, |c| c == Check::ObjectClearance);
    // A sample IK solved, failing the wrench and the margin.
    counts.add_checks(&Check::ALL, |c| matches!(c, Check::Wrench | Check::Margin));
    assert_eq!(counts.samples, 3);
    assert_eq!(
        (counts.get(Check::Band), counts.evaluated(Check::Band)),
        (1, 3)
    );
    assert_eq!(
        (counts.get(Check::Wrench), counts.evaluated(Check::Wrench)),
        (1, 1)
    );
    assert_eq!(counts.never_met(), vec![Check::Wrench, Check::Margin]);
    assert_eq!(
        counts.to_string(),
        "band 1, object clearance 1, wrench 1 of 1, margin 1 of 1 (of 3)"
    );
    let mut merged = CheckCounts::default();
    merged.merge(&counts);
    merged.merge(&counts);
    assert_eq!(merged.evaluated(Check::Margin), 2);
    assert_eq!(merged.never_met(), vec![Check::Wrench, Check::Margin]);
    // One evaluated sample meeting the margin: it is no longer never met.
    merged.add_checks(&Check::ALL, |c| c == Check::Wrench);
    assert_eq!(merged.never_met(), vec![Check::Wrench]);
}

/// `CheckCounts` indexes its counts by discriminant: `Check::ALL` must list every check in
/// declaration order.
#[test]
fn check_all_is_in_declaration_order() {
    for (i, c) in Check::ALL.iter().enumerate() {
        assert_eq!(*c as usize, i, "{c}");
    }
}
