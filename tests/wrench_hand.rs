//! J(q) of a hand configuration: ∇_q J against central differences through the whole chain
//! (FK → closest point and normal → Eq. (5)), on an analytic sphere and on the real mustard scan.

mod common;

use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::field::SphereField;
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real, Vec3};
use dexgrasp::optimisation::hand_j::hand_wrench;
use dexgrasp::wrench::contact::ContactField;
use dexgrasp::wrench::dense::DenseWrenchQp;
use dexgrasp::wrench::qp::WrenchQp;
use dexgrasp::wrench::{FrictionModel, WrenchConfig, WrenchSolver};

fn grasp_config(model: &HandModel) -> HandConfig {
    let mut q = HandConfig::neutral(
        model,
        Iso3::new(Vec3::new(0.01, -0.02, 0.03), Vec3::new(0.2, -1.2, 0.1)),
    );
    for (name, v) in [
        ("joint_1", 0.7),
        ("joint_2", 0.6),
        ("joint_5", 0.8),
        ("joint_6", 0.5),
        ("joint_12", 1.1),
        ("joint_13", 0.6),
        ("joint_14", 0.4),
    ] {
        q.joints[model.joint_index(name).unwrap()] = v;
    }
    q
}

/// Checks ∇_q J against central differences in every direction where J is smooth within ±h
/// (the difference quotients at h and h/2 agree); returns how many directions were checked.
fn check_gradient<F: ContactField + ?Sized>(
    model: &HandModel,
    q: &HandConfig,
    field: &F,
    body_to_world: &Iso3,
    com: &Point3,
    qp: &mut dyn WrenchSolver,
    rel_tol: Real,
) -> usize {
    let mut j_at = |q: &HandConfig| {
        hand_wrench(
            qp,
            model,
            &Kinematics::new(model, q),
            field,
            body_to_world,
            com,
        )
        .unwrap()
    };
    let base = j_at(q);
    assert!(
        base.solution.j > 1e-3,
        "the test needs J > 0 (J = {})",
        base.solution.j
    );
    let scale = base.grad_q.norm();
    let mut checked = 0;
    for i in 0..model.dof() {
        let mut fd = |h: Real| {
            let mut d = vec![0.0; model.dof()];
            d[i] = h;
            let p = j_at(&q.retract(&d)).solution.j;
            d[i] = -h;
            let m = j_at(&q.retract(&d)).solution.j;
            (p - m) / (2.0 * h)
        };
        let (a, b) = (fd(1e-5), fd(5e-6));
        if (a - b).abs() > 1e-3 * scale {
            continue;
        }
        let err = (a - base.grad_q[i]).abs();
        assert!(
            err <= rel_tol * scale,
            "direction {i}: fd {a} vs analytic {} (|∇J| {scale})",
            base.grad_q[i]
        );
        checked += 1;
    }
    checked
}

#[test]
fn grad_q_matches_central_differences_on_a_sphere() {
    let model = HandModel::allegro_right();
    let q = grasp_config(&model);
    let kin = Kinematics::new(&model, &q);
    let tips = kin.planner_tip_centers(&model);
    let center = Point3::from((tips[0].coords + tips[1].coords + tips[2].coords) / 3.0);
    // Off the tips' plane, so that all three touch one cap: no closure, J > 0.
    let up = (tips[1] - tips[0]).cross(&(tips[2] - tips[0])).normalize();
    let ball = SphereField {
        center: Point3::origin(),
        radius: 0.035,
    };
    let c = center + up * 0.04;
    let body_to_world = Iso3::translation(c.x, c.y, c.z);
    for friction in [
        FrictionModel::Circular,
        FrictionModel::InscribedPyramid { faces: 8 },
    ] {
        let config = WrenchConfig {
            friction,
            ..WrenchConfig::refinement(0.035)
        };
        let solvers: [Box<dyn WrenchSolver>; 2] = [
            Box::new(WrenchQp::new(3, config).unwrap()),
            Box::new(DenseWrenchQp::new(3, config).unwrap()),
        ];
        for (name, mut qp) in ["clarabel", "dense"].into_iter().zip(solvers) {
            let n = check_gradient(&model, &q, &ball, &body_to_world, &c, qp.as_mut(), 1e-4);
            assert_eq!(
                n,
                model.dof(),
                "{name} {friction:?}: a sphere is smooth, every direction must check"
            );
        }
    }
}

#[test]
fn grad_q_matches_central_differences_on_the_real_mustard_scan() {
    let model = HandModel::allegro_right();
    let q = grasp_config(&model);
    let kin = Kinematics::new(&model, &q);
    let tips = kin.planner_tip_centers(&model);
    let center = Point3::from((tips[0].coords + tips[1].coords + tips[2].coords) / 3.0);
    let mesh = catalogue::find("006_mustard_bottle")
        .unwrap()
        .load_scan(&common::ycb_dir())
        .unwrap();
    let sdf = ObjectSdf::new(&mesh);
    let com = mesh.center_of_mass();
    // The bottle lying on its side with its centre of mass between the tips.
    let body_to_world = Iso3::translation(center.x - com.x, center.y - com.y, center.z - com.z);
    let config = WrenchConfig::refinement(0.05);
    let mut qp = DenseWrenchQp::new(3, config).unwrap();
    let n = check_gradient(&model, &q, &sdf, &body_to_world, &center, &mut qp, 1e-3);
    assert!(
        n >= 18,
        "only {n} of 22 directions were smooth enough to check"
    );
}
