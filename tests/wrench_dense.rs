//! The dense interior-point solver of Eq. (5) against clarabel (the reference): statuses, J,
//! net wrench, gradients and constraint satisfaction on random and special contact sets,
//! exact f_min scaling, degenerate input, and the gradient against central differences.
//!
//! Tolerances: both solvers stop when sᵀz ≤ tol·max(f_min², J) with the duality gap bounding
//! J − J*, so with the dense default tol = 1e-8 and clarabel at 1e-11 the J values agree to
//! 2e-8·max(f_min², J); with the dense solver at 1e-10 they agree to max(1e-9 f_min², 1e-6 J).
//! Forces are compared only where the optimum is unique (internal squeezing forces in all
//! friction cones leave a ray of optimal forces, where ∇_p J is not defined); the net wrench
//! is unique and compared always, to √ of the J tolerance (J(w) − J* ≥ ‖w − w*‖²). The same
//! √gap error reaches the forces along directions where J is flat, so the gradients agree to
//! about √(gap/J): 1e-3 of the largest gradient at the default tolerance, 1e-4 at 1e-10.

use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::wrench::cone::{friction_margin, TangentBasis};
use dexgrasp::wrench::dense::{solve_wrench_dense, DenseWrenchQp};
use dexgrasp::wrench::qp::{solve_wrench, QpSettings, WrenchQp, WrenchSolution, WrenchStatus};
use dexgrasp::wrench::{Contact, FrictionModel, WrenchConfig, WrenchError, WrenchSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

use common::{
    check_gradient_central_differences, on_ellipsoid, on_sphere, random_ellipsoid_set,
    tight_qp_settings, wrench_cfg, FRICTION_MODELS,
};

fn ring(degs: [Real; 3], tilt: Real) -> Vec<Contact> {
    degs.iter()
        .map(|d| {
            let (c, s) = (d.to_radians().cos(), d.to_radians().sin());
            on_sphere(0.04, Vec3::new(c * tilt.cos(), s * tilt.cos(), tilt.sin()))
        })
        .collect()
}

/// Minimum-force and friction constraints of `model` hold for the dense forces to 1e-9 N.
fn assert_feasible(s: &WrenchSolution, contacts: &[Contact], config: &WrenchConfig) {
    for (i, (f, c)) in s.forces.iter().zip(contacts).enumerate() {
        let n = c.normal;
        assert!(
            -f.dot(&n) >= config.f_min - 1e-9,
            "contact {i}: normal force {}",
            -f.dot(&n)
        );
        match config.friction {
            FrictionModel::Circular => {
                let m = friction_margin(f, &n, config.mu);
                assert!(m >= -1e-9, "contact {i}: cone margin {m}");
            }
            model => {
                let basis = TangentBasis::with_axis(&n, &s.reference_axes[i]).unwrap();
                for row in model.face_rows() {
                    let v = row.row(&n, &basis, config.mu).dot(f);
                    assert!(v <= 1e-9, "contact {i}: face row {v}");
                }
            }
        }
    }
}

/// Dense (`d`) against clarabel (`c`): status, J within `j_tol`, net wrench within 2√`j_tol`,
/// and where the forces agree to 0.1·`g_tol` (unique optimum) ∇_p J, ∇_n̂ J and ∇_c J to
/// `g_tol` of the largest gradient.
/// Returns whether the forces and gradients were compared.
fn assert_agree(
    d: &WrenchSolution,
    c: &WrenchSolution,
    j_tol: Real,
    g_tol: Real,
    what: &str,
) -> bool {
    assert_eq!(d.status, c.status, "{what}: J {} vs {}", d.j, c.j);
    assert!(
        (d.j - c.j).abs() <= j_tol,
        "{what}: J {} vs {} (tolerance {j_tol:e})",
        d.j,
        c.j
    );
    // J = ‖w‖² with w* the projection of 0 onto a convex set: J(w) − J* ≥ ‖w − w*‖².
    let wtol = 2.0 * j_tol.sqrt();
    assert!(
        (d.net_force - c.net_force).norm() <= wtol,
        "{what}: net force {} vs {}",
        d.net_force,
        c.net_force
    );
    assert!(
        (d.net_torque - c.net_torque).norm() <= 0.05 * wtol,
        "{what}: net torque"
    );
    // Gradient errors scale as √(gap/J): compare them where J > 1e-2 f_min².
    if c.j <= 1e-2 {
        return false;
    }
    let gscale = c
        .grad_points
        .iter()
        .chain(&c.grad_normals)
        .map(|g| g.norm())
        .fold(c.grad_com.norm(), Real::max);
    let unique = d
        .forces
        .iter()
        .zip(&c.forces)
        .all(|(a, b)| (a - b).norm() <= 0.1 * g_tol * (1.0 + b.norm()));
    if unique {
        assert!(
            (d.grad_com - c.grad_com).norm() <= g_tol * gscale,
            "{what}: grad_com {} vs {}",
            d.grad_com,
            c.grad_com
        );
        for i in 0..d.forces.len() {
            let ep = (d.grad_points[i] - c.grad_points[i]).norm();
            let en = (d.grad_normals[i] - c.grad_normals[i]).norm();
            assert!(
                ep <= g_tol * gscale && en <= g_tol * gscale,
                "{what}: contact {i} gradient errors {ep:e}, {en:e} of {gscale}"
            );
        }
        assert!((d.dj_df_min - c.dj_df_min).abs() <= g_tol * (1.0 + c.dj_df_min));
    }
    unique
}

#[test]
fn agrees_with_clarabel_on_random_contact_sets() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let shapes = [Vec3::new(0.05, 0.04, 0.08), Vec3::new(0.04, 0.04, 0.04)];
    for model in FRICTION_MODELS {
        for mu in [0.3, 0.4] {
            let config = wrench_cfg(model, mu);
            let mut clar = WrenchQp::with_settings(3, config, tight_qp_settings()).unwrap();
            let mut dense = DenseWrenchQp::new(3, config).unwrap();
            let (mut compared, mut solved, mut closures) = (0, 0, 0);
            for t in 0..200 {
                let contacts = random_ellipsoid_set(&mut rng, &shapes[t % 2], 3);
                let com = Point3::new(
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                    rng.random_range(-0.01..0.01),
                );
                let c = clar.solve(&contacts, &com).unwrap();
                let d = dense.solve(&contacts, &com).unwrap();
                assert!(
                    matches!(d.status, WrenchStatus::Closure | WrenchStatus::NoClosure),
                    "{model:?}: dense {:?}",
                    d.solver_status
                );
                assert_feasible(&d, &contacts, &config);
                if matches!(c.status, WrenchStatus::SolverFailed(_)) {
                    continue;
                }
                solved += 1;
                closures += usize::from(d.is_closure());
                let j_tol = 2e-8 * c.j.max(1.0);
                compared += usize::from(assert_agree(&d, &c, j_tol, 1e-3, &format!("{model:?}")));
            }
            assert!(solved >= 195, "{model:?}: clarabel solved only {solved}");
            assert!(compared >= 50, "{model:?}: only {compared} unique optima");
            assert!(
                (5..195).contains(&closures),
                "{model:?}: {closures} closures"
            );
        }
    }
}

#[test]
fn tight_tolerance_agrees_to_1e9() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let config = wrench_cfg(FrictionModel::Circular, 0.4);
    let mut clar = WrenchQp::with_settings(3, config, tight_qp_settings()).unwrap();
    let tight = QpSettings {
        tol: 1e-10,
        ..QpSettings::default()
    };
    let mut dense = DenseWrenchQp::with_settings(3, config, tight).unwrap();
    for _ in 0..300 {
        let contacts = random_ellipsoid_set(&mut rng, &Vec3::new(0.05, 0.04, 0.08), 3);
        let com = Point3::origin();
        let c = clar.solve(&contacts, &com).unwrap();
        let d = dense.solve(&contacts, &com).unwrap();
        assert_eq!(d.solver_status, clarabel::solver::SolverStatus::Solved);
        assert_agree(&d, &c, 1e-9_f64.max(1e-6 * c.j), 1e-4, "tight");
    }
}

#[test]
fn special_cases_match_the_clarabel_tests() {
    let o = Point3::origin();
    let half: Vec<Contact> = (0..3)
        .map(|i| {
            let az = 2.0 * std::f64::consts::PI * i as Real / 3.0 + 0.2;
            ring([az.to_degrees(), 0.0, 0.0], 60f64.to_radians())[0]
        })
        .collect();
    for model in FRICTION_MODELS {
        // Equator at 120°: J = 0 with normal forces.
        let eq = ring([0.0, 120.0, 240.0], 0.0);
        let s = solve_wrench_dense(&eq, &o, &wrench_cfg(model, 0.4)).unwrap();
        assert_eq!(s.status, WrenchStatus::Closure, "{model:?}");
        assert!(s.j < 1e-9, "{model:?}: J = {}", s.j);
        assert_feasible(&s, &eq, &wrench_cfg(model, 0.4));
        // Normals in one half-space (30° from +z): no closure, J above the bound.
        let rho = if model == FrictionModel::PaperPyramid {
            0.4 * 2f64.sqrt()
        } else {
            0.4
        };
        let bound = (3.0 * (30f64.to_radians().cos() - rho * 0.5)).powi(2);
        let s = solve_wrench_dense(&half, &o, &wrench_cfg(model, 0.4)).unwrap();
        assert_eq!(s.status, WrenchStatus::NoClosure, "{model:?}");
        assert!(s.j >= bound - 1e-6, "{model:?}: J = {} < {bound}", s.j);
        let c = solve_wrench(&half, &o, &wrench_cfg(model, 0.4)).unwrap();
        assert!((s.j - c.j).abs() < 1e-7 * (1.0 + c.j), "{model:?}");
        // μ → 0: unbalanced normals give J = 4 − √3, balanced ones close.
        let s = solve_wrench_dense(&ring([0.0, 60.0, 150.0], 0.0), &o, &wrench_cfg(model, 1e-6))
            .unwrap();
        assert_eq!(s.status, WrenchStatus::NoClosure, "{model:?}");
        assert!(
            (s.j - (4.0 - 3f64.sqrt())).abs() < 1e-4,
            "{model:?}: {}",
            s.j
        );
        let s = solve_wrench_dense(
            &ring([0.0, 100.0, 200.0], 0.0),
            &o,
            &wrench_cfg(model, 1e-6),
        )
        .unwrap();
        assert_eq!(s.status, WrenchStatus::Closure, "{model:?}");
        assert!(s.j < 1e-9, "{model:?}: balanced J = {}", s.j);
    }
}

/// The dense solver works in units of f_min, so scaling f_min scales forces and duals
/// exactly and J by its square.
#[test]
fn f_min_scales_the_solution_exactly() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for model in FRICTION_MODELS {
        for _ in 0..20 {
            let contacts = random_ellipsoid_set(&mut rng, &Vec3::new(0.05, 0.04, 0.08), 3);
            let c1 = wrench_cfg(model, 0.3);
            let c3 = WrenchConfig { f_min: 3.0, ..c1 };
            let o = Point3::origin();
            let (s1, s3) = (
                solve_wrench_dense(&contacts, &o, &c1).unwrap(),
                solve_wrench_dense(&contacts, &o, &c3).unwrap(),
            );
            assert_eq!(s1.status, s3.status);
            assert_eq!(s1.iterations, s3.iterations);
            assert!((s3.j - 9.0 * s1.j).abs() <= 1e-12 * (1.0 + s3.j));
            for (f1, f3) in s1.forces.iter().zip(&s3.forces) {
                assert!((f3 - f1 * 3.0).norm() <= 1e-12 * (1.0 + f3.norm()));
            }
            for (g1, g3) in s1.grad_normals.iter().zip(&s3.grad_normals) {
                assert!((g3 - g1 * 9.0).norm() <= 1e-10 * (1.0 + g3.norm()));
            }
            if s1.j > 1e-3 {
                assert!((s1.dj_df_min - 2.0 * s1.j).abs() < 1e-6 * (1.0 + s1.j));
            }
        }
    }
}

#[test]
fn gradient_matches_central_differences() {
    let ax = Vec3::new(0.05, 0.04, 0.08);
    let contacts = vec![
        on_ellipsoid(&ax, 0.5, 0.3),
        on_ellipsoid(&ax, 0.9, 2.5),
        on_ellipsoid(&ax, 1.2, 4.4),
    ];
    let com = Point3::new(0.003, -0.002, 0.01);
    for model in FRICTION_MODELS {
        let mut qp =
            DenseWrenchQp::with_settings(3, wrench_cfg(model, 0.5), tight_qp_settings()).unwrap();
        check_gradient_central_differences(
            &contacts,
            &com,
            1e-6,
            1e-4,
            &format!("{model:?}"),
            |cs, c, axes| {
                match axes {
                    None => qp.solve(cs, c),
                    Some(axes) => qp.solve_with_axes(cs, c, axes),
                }
                .unwrap()
            },
        );
    }
}

#[test]
fn fixed_axes_match_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let config = wrench_cfg(FrictionModel::PaperPyramid, 0.4);
    let mut clar = WrenchQp::with_settings(3, config, tight_qp_settings()).unwrap();
    let mut dense = DenseWrenchQp::new(3, config).unwrap();
    for _ in 0..30 {
        let contacts = random_ellipsoid_set(&mut rng, &Vec3::new(0.05, 0.04, 0.08), 3);
        let axes: Vec<Vec3> = contacts
            .iter()
            .map(|c| c.normal.cross(&Vec3::new(0.3, 0.9, -0.2)).normalize())
            .collect();
        let o = Point3::origin();
        let c = clar.solve_with_axes(&contacts, &o, &axes).unwrap();
        let d = dense.solve_with_axes(&contacts, &o, &axes).unwrap();
        assert_eq!(d.reference_axes, axes);
        if !matches!(c.status, WrenchStatus::SolverFailed(_)) {
            assert_agree(&d, &c, 2e-8 * c.j.max(1.0), 1e-3, "axes");
        }
    }
}

#[test]
fn degenerate_input_is_an_error_not_a_panic() {
    let good = ring([0.0, 120.0, 240.0], 0.0);
    let o = Point3::origin();
    let c = wrench_cfg(FrictionModel::Circular, 0.4);
    let both = |cs: &[Contact], com: &Point3, conf: &WrenchConfig| {
        let d = solve_wrench_dense(cs, com, conf).unwrap_err();
        assert_eq!(d, solve_wrench(cs, com, conf).unwrap_err());
        d
    };
    assert_eq!(
        both(&good[..2], &o, &c),
        WrenchError::TooFewContacts { got: 2 }
    );
    let mut cs = good.clone();
    cs[1].point.x = Real::NAN;
    assert_eq!(both(&cs, &o, &c), WrenchError::NonFinitePoint { index: 1 });
    let mut cs = good.clone();
    cs[0].normal = Vec3::zeros();
    assert!(matches!(
        both(&cs, &o, &c),
        WrenchError::BadNormal { index: 0, .. }
    ));
    let mut cs = good.clone();
    cs[2].point = cs[0].point;
    assert_eq!(
        both(&cs, &o, &c),
        WrenchError::CoincidentPoints { i: 0, j: 2 }
    );
    for conf in [
        WrenchConfig { mu: 0.0, ..c },
        WrenchConfig { f_min: -1.0, ..c },
        WrenchConfig {
            torque_length: -1.0,
            ..c
        },
        WrenchConfig {
            friction: FrictionModel::InscribedPyramid { faces: 2 },
            ..c
        },
    ] {
        assert!(matches!(
            both(&good, &o, &conf),
            WrenchError::BadParameter { .. }
        ));
        assert!(DenseWrenchQp::new(3, conf).is_err());
    }
    let mut qp = DenseWrenchQp::new(3, wrench_cfg(FrictionModel::PaperPyramid, 0.4)).unwrap();
    let four = [good.clone(), vec![on_sphere(0.04, Vec3::z())]].concat();
    assert_eq!(
        qp.solve(&four, &o).unwrap_err(),
        WrenchError::ContactCountMismatch {
            expected: 3,
            got: 4
        }
    );
    let axes = vec![good[0].normal, Vec3::z(), Vec3::z()];
    assert_eq!(
        qp.solve_with_axes(&good, &o, &axes).unwrap_err(),
        WrenchError::BadReferenceAxis { index: 0 }
    );
    assert!(qp.solve(&good, &o).unwrap().j < 1e-9);
    // Extreme but valid input: tiny μ, far centre of mass, nearly coincident points.
    let mut cs = good.clone();
    cs[1].point = cs[0].point + Vec3::new(1e-9, 0.0, 0.0);
    let s = solve_wrench_dense(
        &cs,
        &Point3::new(10.0, 0.0, 0.0),
        &WrenchConfig { mu: 1e-12, ..c },
    )
    .unwrap();
    assert!(s.j.is_finite() || matches!(s.status, WrenchStatus::SolverFailed(_)));
}

#[test]
fn set_config_switches_models() {
    let contacts = ring([0.0, 60.0, 150.0], 0.3);
    let o = Point3::origin();
    let mut qp = DenseWrenchQp::new(3, wrench_cfg(FrictionModel::Circular, 0.4)).unwrap();
    for model in FRICTION_MODELS {
        qp.set_config(wrench_cfg(model, 0.4)).unwrap();
        let d = qp.solve(&contacts, &o).unwrap();
        let c = solve_wrench(&contacts, &o, &wrench_cfg(model, 0.4)).unwrap();
        assert_eq!(d.duals.len(), c.duals.len(), "{model:?}");
        assert_eq!(d.status, c.status, "{model:?}");
        assert!((d.j - c.j).abs() <= 2e-8 * c.j.max(1.0) + 1e-8, "{model:?}");
    }
    assert!(qp
        .set_config(WrenchConfig {
            mu: -1.0,
            ..*qp.config()
        })
        .is_err());
    assert_eq!(qp.contact_count(), 3);
}
