//! Eq. (5), the wrench QP: closure cases, friction certificates, scaling laws, degenerate
//! input, solver reuse, model ordering, and the envelope gradient against central differences.

use dexgrasp::math::{Mat3, Point3, Real, Vec3};
use dexgrasp::wrench::cone::{certify_friction, TangentBasis};
use dexgrasp::wrench::gradient::chain_to_q;
use dexgrasp::wrench::qp::{solve_wrench, WrenchQp, WrenchSolution, WrenchStatus};
use dexgrasp::wrench::{Contact, FrictionModel, WrenchConfig, WrenchError, WrenchSolver};
use nalgebra::Matrix3xX;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

mod common;

use common::{
    check_gradient_central_differences, on_ellipsoid, on_sphere, random_ellipsoid_set,
    tight_qp_settings, wrench_cfg, FRICTION_MODELS,
};

fn equator(r: Real) -> Vec<Contact> {
    (0..3)
        .map(|i| {
            let th = 2.0 * std::f64::consts::PI * i as Real / 3.0;
            on_sphere(r, Vec3::new(th.cos(), th.sin(), 0.0))
        })
        .collect()
}

/// Three contacts at polar angle 30° from +z: nᵢ·nⱼ = 0.625 for every pair.
fn half_space(r: Real) -> Vec<Contact> {
    let pol: Real = 30f64.to_radians();
    (0..3)
        .map(|i| {
            let az = 2.0 * std::f64::consts::PI * i as Real / 3.0 + 0.2;
            on_sphere(
                r,
                Vec3::new(pol.sin() * az.cos(), pol.sin() * az.sin(), pol.cos()),
            )
        })
        .collect()
}

fn random_set(rng: &mut ChaCha8Rng) -> Vec<Contact> {
    random_ellipsoid_set(rng, &Vec3::new(0.05, 0.04, 0.08), 3)
}

fn solve(contacts: &[Contact], config: &WrenchConfig) -> WrenchSolution {
    solve_wrench(contacts, &Point3::origin(), config).expect("valid input")
}

#[test]
fn equator_120_degrees_balances_with_normal_forces() {
    let contacts = equator(0.04);
    for model in FRICTION_MODELS {
        let s = solve(&contacts, &wrench_cfg(model, 0.4));
        assert_eq!(s.status, WrenchStatus::Closure, "{model:?}");
        assert!(s.j < 1e-9, "{model:?}: J = {}", s.j);
        for (f, c) in s.forces.iter().zip(&contacts) {
            assert!(
                -f.dot(&c.normal) >= 1.0 - 1e-7,
                "{model:?}: normal force {f}"
            );
        }
        let g: Real = s
            .grad_points
            .iter()
            .chain(&s.grad_normals)
            .map(|g| g.norm())
            .sum();
        assert!(g < 1e-4, "{model:?}: gradient {g} at J = 0");
        if model != FrictionModel::PaperPyramid {
            assert!(
                certify_friction(&s.forces, &contacts, 0.4, 1e-6),
                "{model:?}"
            );
        }
    }
}

/// Contacts on a horizontal ring whose normals tilt up by α with tan α = 1.2 μ, and tangent
/// bases turned 45° from the slope: only the paper pyramid's corner (√2 μ) balances them.
#[test]
fn paper_pyramid_corner_forces_do_not_certify() {
    let mu: Real = 0.4;
    let alpha = (1.2 * mu).atan();
    let mut contacts = Vec::new();
    let mut axes = Vec::new();
    for i in 0..3 {
        let th = 2.0 * std::f64::consts::PI * i as Real / 3.0;
        let radial = Vec3::new(th.cos(), th.sin(), 0.0);
        let n = radial * alpha.cos() + Vec3::z() * alpha.sin();
        let slope = Vec3::z() * alpha.cos() - radial * alpha.sin();
        let azimuth = n.cross(&slope);
        let t1 = (slope + azimuth).normalize();
        axes.push(n.cross(&t1));
        contacts.push(Contact {
            point: Point3::from(radial * 0.04),
            normal: n,
        });
    }
    let com = Point3::origin();
    let mut paper = WrenchQp::new(3, wrench_cfg(FrictionModel::PaperPyramid, mu)).unwrap();
    let sp = paper.solve_with_axes(&contacts, &com, &axes).unwrap();
    let b = TangentBasis::with_axis(&contacts[0].normal, &axes[0]).unwrap();
    assert!((b.t1.dot(&Vec3::z()) - alpha.cos() / 2f64.sqrt()).abs() < 1e-12);
    assert_eq!(sp.status, WrenchStatus::Closure);
    assert!(sp.j < 1e-9, "paper J = {}", sp.j);
    assert!(!certify_friction(&sp.forces, &contacts, mu, 1e-3));
    let worst = sp
        .forces
        .iter()
        .zip(&contacts)
        .map(|(f, c)| {
            let fn_ = -f.dot(&c.normal);
            (f + c.normal * fn_).norm() / fn_
        })
        .fold(0.0, Real::max);
    assert!(worst >= 1.2 * mu - 1e-6, "tangential ratio {worst}");

    let sc = solve(&contacts, &wrench_cfg(FrictionModel::Circular, mu));
    assert_eq!(sc.status, WrenchStatus::NoClosure);
    assert!(sc.j > 1e-2, "circular J = {}", sc.j);
    assert!(certify_friction(&sc.forces, &contacts, mu, 1e-6));
    let mut ins = WrenchQp::new(
        3,
        wrench_cfg(FrictionModel::InscribedPyramid { faces: 8 }, mu),
    )
    .unwrap();
    let si = ins.solve_with_axes(&contacts, &com, &axes).unwrap();
    assert!(
        si.j >= sc.j - 1e-8,
        "inscribed {} < circular {}",
        si.j,
        sc.j
    );
    assert!(certify_friction(&si.forces, &contacts, mu, 1e-6));
}

#[test]
fn normals_in_one_half_space_cannot_balance() {
    let contacts = half_space(0.04);
    for i in 0..3 {
        for j in i + 1..3 {
            assert!(contacts[i].normal.dot(&contacts[j].normal) > 0.6);
        }
    }
    // With tangential ratio ρ ≤ μ (√2 μ for the paper pyramid), every force has
    // f·ẑ ≤ f_n(ρ sin 30° − cos 30°), so ‖Σf‖² ≥ (3 f_min (cos 30° − ρ sin 30°))².
    for model in FRICTION_MODELS {
        let rho = if model == FrictionModel::PaperPyramid {
            0.4 * 2f64.sqrt()
        } else {
            0.4
        };
        let bound = (3.0 * (30f64.to_radians().cos() - rho * 0.5)).powi(2);
        let s = solve(&contacts, &wrench_cfg(model, 0.4));
        assert_eq!(s.status, WrenchStatus::NoClosure, "{model:?}");
        assert!(s.j >= bound - 1e-6, "{model:?}: J = {} < {bound}", s.j);
    }
}

#[test]
fn f_min_scales_forces_linearly_and_j_quadratically() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let sets = [half_space(0.04), random_set(&mut rng), random_set(&mut rng)];
    for contacts in &sets {
        for model in [
            FrictionModel::Circular,
            FrictionModel::InscribedPyramid { faces: 8 },
        ] {
            let c1 = wrench_cfg(model, 0.3);
            let c3 = WrenchConfig { f_min: 3.0, ..c1 };
            let (s1, s3) = (solve(contacts, &c1), solve(contacts, &c3));
            assert_eq!(s1.status, s3.status);
            assert!(
                (s3.j - 9.0 * s1.j).abs() <= 1e-7 + 1e-6 * s3.j,
                "{} vs {}",
                s3.j,
                s1.j
            );
            let tol = 1e-4 * (1.0 + s3.net_force.norm());
            assert!((s3.net_force - s1.net_force * 3.0).norm() < tol);
            assert!((s3.net_torque - s1.net_torque * 3.0).norm() < 0.05 * tol);
            if s1.j > 1e-3 {
                for (f1, f3) in s1.forces.iter().zip(&s3.forces) {
                    assert!(
                        (f3 - f1 * 3.0).norm() < 1e-4 * (1.0 + f3.norm()),
                        "{f1} {f3}"
                    );
                }
                for (g1, g3) in s1.grad_normals.iter().zip(&s3.grad_normals) {
                    assert!((g3 - g1 * 9.0).norm() < 1e-4 * (1.0 + g3.norm()));
                }
                // Euler: J is homogeneous of degree 2 in f_min, so f_min ∂J/∂f_min = 2J.
                assert!((s1.dj_df_min - 2.0 * s1.j).abs() < 1e-5 * (1.0 + s1.j));
            }
        }
    }
}

/// With μ → 0 only the normal forces remain. Normals at 0°, 60°, 150° lie in an open
/// half-plane (w at 75° has w·n̂ᵢ ≥ cos 75°), so friction below cos 75° cannot close the gap
/// even with large forces; normals at 0°, 100°, 200° balance with positive normal forces.
/// (An antipodal pair would balance anything for any μ > 0 by squeezing with forces ~1/μ.)
#[test]
fn frictionless_equilibrium_needs_balanced_normals() {
    let mu = 1e-6;
    let ring = |degs: [Real; 3]| -> Vec<Contact> {
        degs.iter()
            .map(|d| {
                on_sphere(
                    0.04,
                    Vec3::new(d.to_radians().cos(), d.to_radians().sin(), 0.0),
                )
            })
            .collect()
    };
    let unbalanced = ring([0.0, 60.0, 150.0]);
    let balanced = ring([0.0, 100.0, 200.0]);
    // μ = 0 optimum: radial forces (no torque) at f_min each, since S = n₀ + n₆₀ + n₁₅₀ has
    // S·nᵢ > 0 for every i; J₀ = ‖S‖² = 4 − √3.
    let j0 = 4.0 - 3f64.sqrt();
    for model in FRICTION_MODELS {
        let s = solve(&unbalanced, &wrench_cfg(model, mu));
        assert_eq!(s.status, WrenchStatus::NoClosure, "{model:?}");
        assert!(
            s.j > 0.1 && (s.j - j0).abs() < 1e-4,
            "{model:?}: J = {} vs {j0}",
            s.j
        );
        let b = solve(&balanced, &wrench_cfg(model, mu));
        assert_eq!(b.status, WrenchStatus::Closure, "{model:?}");
        assert!(b.j < 1e-9, "{model:?}: balanced J = {}", b.j);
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
    for model in [
        FrictionModel::Circular,
        FrictionModel::InscribedPyramid { faces: 8 },
        FrictionModel::PaperPyramid,
    ] {
        let config = wrench_cfg(model, 0.5);
        let mut qp = WrenchQp::with_settings(3, config, tight_qp_settings()).unwrap();
        let s = check_gradient_central_differences(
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
        for (g, c) in s.grad_normals.iter().zip(&contacts) {
            assert!(g.dot(&c.normal).abs() < 1e-12);
        }
        let gn: Real = s.grad_normals.iter().map(|g| g.norm()).sum();
        assert!(
            gn > 0.1,
            "{model:?}: normal gradient should be non-trivial, got {gn}"
        );
    }
}

/// A sphere object of radius R at the origin touched by tip spheres whose centres move
/// linearly with q: p = R t̂, n̂ = t̂, ∂p/∂t = R(I − t̂t̂ᵀ)/‖t‖, ∂n̂/∂t = (I − t̂t̂ᵀ)/‖t‖.
#[test]
fn chain_to_q_matches_differences_through_tip_motion() {
    let r = 0.04;
    let nq = 5;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let base = [
        Vec3::new(0.05, 0.0, 0.03),
        Vec3::new(-0.02, 0.05, 0.02),
        Vec3::new(-0.03, -0.04, 0.04),
    ];
    let jac: Vec<Matrix3xX<Real>> = (0..3)
        .map(|_| Matrix3xX::from_fn(nq, |_, _| rng.random_range(-0.02..0.02)))
        .collect();
    let tips = |q: &[Real]| -> Vec<Vec3> {
        (0..3)
            .map(|i| base[i] + &jac[i] * nalgebra::DVector::from_column_slice(q))
            .collect()
    };
    let contacts_of = |t: &[Vec3]| -> Vec<Contact> { t.iter().map(|t| on_sphere(r, *t)).collect() };
    let config = wrench_cfg(FrictionModel::Circular, 0.3);
    let mut qp = WrenchQp::with_settings(3, config, tight_qp_settings()).unwrap();
    let q0 = vec![0.1, -0.2, 0.3, 0.0, 0.5];
    let t0 = tips(&q0);
    let s = qp.solve(&contacts_of(&t0), &Point3::origin()).unwrap();
    assert!(s.j > 0.05, "J = {}", s.j);
    let (dp, dn): (Vec<Mat3>, Vec<Mat3>) = t0
        .iter()
        .map(|t| {
            let u = t.normalize();
            let proj = (Mat3::identity() - u * u.transpose()) / t.norm();
            (proj * r, proj)
        })
        .unzip();
    let g = chain_to_q(&s.grad_points, &s.grad_normals, &dp, &dn, &jac).unwrap();
    assert_eq!(g.len(), nq);
    let h = 1e-5;
    for k in 0..nq {
        let (mut qp_, mut qm) = (q0.clone(), q0.clone());
        qp_[k] += h;
        qm[k] -= h;
        let jp = qp
            .solve(&contacts_of(&tips(&qp_)), &Point3::origin())
            .unwrap()
            .j;
        let jm = qp
            .solve(&contacts_of(&tips(&qm)), &Point3::origin())
            .unwrap()
            .j;
        let fd = (jp - jm) / (2.0 * h);
        assert!(
            (fd - g[k]).abs() < 1e-4 * (1.0 + g[k].abs()),
            "q{k}: fd {fd} vs {}",
            g[k]
        );
    }
    let bad = chain_to_q(&s.grad_points, &s.grad_normals, &dp[..2], &dn, &jac);
    assert!(matches!(bad, Err(WrenchError::DimensionMismatch(_))));
}

#[test]
fn degenerate_input_is_an_error_not_a_panic() {
    let good = equator(0.04);
    let o = Point3::origin();
    let c = wrench_cfg(FrictionModel::Circular, 0.4);
    let err = |cs: &[Contact], com: &Point3, conf: &WrenchConfig| {
        solve_wrench(cs, com, conf).unwrap_err()
    };
    assert_eq!(
        err(&good[..2], &o, &c),
        WrenchError::TooFewContacts { got: 2 }
    );
    assert_eq!(err(&[], &o, &c), WrenchError::TooFewContacts { got: 0 });
    let mut cs = good.clone();
    cs[1].point.x = Real::NAN;
    assert_eq!(err(&cs, &o, &c), WrenchError::NonFinitePoint { index: 1 });
    let mut cs = good.clone();
    cs[2].point.y = Real::INFINITY;
    assert_eq!(err(&cs, &o, &c), WrenchError::NonFinitePoint { index: 2 });
    assert_eq!(
        err(&good, &Point3::new(0.0, Real::NAN, 0.0), &c),
        WrenchError::NonFinitePoint { index: 3 }
    );
    let mut cs = good.clone();
    cs[0].normal = Vec3::zeros();
    assert!(matches!(
        err(&cs, &o, &c),
        WrenchError::BadNormal { index: 0, .. }
    ));
    let mut cs = good.clone();
    cs[1].normal.z = Real::NAN;
    assert!(matches!(
        err(&cs, &o, &c),
        WrenchError::BadNormal { index: 1, .. }
    ));
    let mut cs = good.clone();
    cs[1].normal *= 2.0;
    assert!(matches!(
        err(&cs, &o, &c),
        WrenchError::BadNormal { index: 1, .. }
    ));
    let mut cs = good.clone();
    cs[2].point = cs[0].point;
    assert_eq!(
        err(&cs, &o, &c),
        WrenchError::CoincidentPoints { i: 0, j: 2 }
    );
    for (name, conf) in [
        ("mu", WrenchConfig { mu: 0.0, ..c }),
        ("mu", WrenchConfig { mu: Real::NAN, ..c }),
        ("f_min", WrenchConfig { f_min: -1.0, ..c }),
        ("f_min", WrenchConfig { f_min: 0.0, ..c }),
        (
            "torque_length",
            WrenchConfig {
                torque_length: 0.0,
                ..c
            },
        ),
        (
            "torque_length",
            WrenchConfig {
                torque_length: Real::INFINITY,
                ..c
            },
        ),
        (
            "faces",
            WrenchConfig {
                friction: FrictionModel::InscribedPyramid { faces: 2 },
                ..c
            },
        ),
    ] {
        match err(&good, &o, &conf) {
            WrenchError::BadParameter { name: n, .. } => assert_eq!(n, name),
            e => panic!("{name}: unexpected {e:?}"),
        }
        assert!(WrenchQp::new(3, conf).is_err());
    }
    assert!(matches!(
        WrenchQp::new(2, c),
        Err(WrenchError::TooFewContacts { got: 2 })
    ));
    let mut qp = WrenchQp::new(3, wrench_cfg(FrictionModel::PaperPyramid, 0.4)).unwrap();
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
    assert!(matches!(
        qp.solve_with_axes(&good, &o, &axes[..2]),
        Err(WrenchError::DimensionMismatch(_))
    ));
    // The solver still works after refusing bad input.
    assert!(qp.solve(&good, &o).unwrap().j < 1e-9);
}

#[test]
fn reused_solver_matches_one_shot_solves() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for model in [
        FrictionModel::Circular,
        FrictionModel::InscribedPyramid { faces: 8 },
        FrictionModel::PaperPyramid,
    ] {
        let config = wrench_cfg(model, 0.4);
        let mut qp = WrenchQp::new(3, config).unwrap();
        let mut closures = 0;
        for _ in 0..150 {
            let contacts = random_set(&mut rng);
            let com = Point3::new(
                rng.random_range(-0.01..0.01),
                0.0,
                rng.random_range(-0.01..0.01),
            );
            let a = qp.solve(&contacts, &com).unwrap();
            let b = solve_wrench(&contacts, &com, &config).unwrap();
            assert!(
                !matches!(a.status, WrenchStatus::SolverFailed(_)),
                "{model:?}: {:?}",
                a.status
            );
            assert_eq!(a.status, b.status, "{model:?}: J {} vs {}", a.j, b.j);
            assert!(
                (a.j - b.j).abs() <= 1e-7 + 1e-6 * b.j,
                "{model:?}: {} vs {}",
                a.j,
                b.j
            );
            assert!((a.net_force - b.net_force).norm() <= 1e-4 * (1.0 + b.net_force.norm()));
            closures += usize::from(a.is_closure());
            if model != FrictionModel::PaperPyramid {
                assert!(
                    certify_friction(&a.forces, &contacts, 0.4, 1e-6),
                    "{model:?}"
                );
            }
        }
        assert!(
            (5..145).contains(&closures),
            "{model:?}: {closures} closures of 150"
        );
    }
}

#[test]
fn nested_models_order_j() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut strict = 0;
    for _ in 0..150 {
        let contacts = random_set(&mut rng);
        let j = |m| solve(&contacts, &wrench_cfg(m, 0.4)).j;
        let (ji, jc, jp) = (
            j(FrictionModel::InscribedPyramid { faces: 8 }),
            j(FrictionModel::Circular),
            j(FrictionModel::PaperPyramid),
        );
        assert!(ji >= jc - 1e-7, "inscribed {ji} < circular {jc}");
        assert!(jc >= jp - 1e-7, "circular {jc} < paper {jp}");
        let j4 = j(FrictionModel::InscribedPyramid { faces: 4 });
        assert!(j4 >= jc - 1e-7, "inscribed-4 {j4} < circular {jc}");
        strict += usize::from(ji > jc + 1e-4 && jc > jp + 1e-4);
    }
    assert!(strict > 5, "only {strict} sets separate the models");
}
