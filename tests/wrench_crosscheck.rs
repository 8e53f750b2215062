//! Two independent answers to "is this grasp in wrench closure?": the QP of Eq. (5) (J ≈ 0)
//! and the Ferrari–Canny ε from an exact convex hull in R⁶ (Q1 > 0). With the same friction
//! polyhedron (the 8-face inscribed pyramid, whose 8 edges are Q1's primitive forces) they must
//! agree on every random contact set, up to the QP tolerance.

use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::wrench::cone::{reference_axis, TangentBasis};
use dexgrasp::wrench::metrics::{ferrari_canny_wrenches, primitive_wrenches};
use dexgrasp::wrench::qp::{solve_wrench, WrenchStatus};
use dexgrasp::wrench::{Contact, FrictionModel, WrenchConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

mod common;

use common::random_ellipsoid_set;

#[test]
fn j_is_zero_exactly_when_q1_is_positive() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let com = Point3::origin();
    let (length, mu) = (0.05, 0.5);
    let config = WrenchConfig {
        friction: FrictionModel::InscribedPyramid { faces: 8 },
        ..WrenchConfig::dataset(length)
    };
    let config = WrenchConfig { mu, ..config };
    let (mut closure, mut open, mut borderline) = (0, 0, 0);
    for _ in 0..400 {
        let contacts = random_ellipsoid_set(&mut rng, &Vec3::new(0.05, 0.035, 0.08), 3);
        let s = solve_wrench(&contacts, &com, &config).unwrap();
        // The QP's face k has normal angle 2πk/8, so its edges lie at 2πk/8 + π/8: rotate Q1's
        // first tangent by π/8 so that both use the same eight edges.
        let wrenches: Vec<_> = contacts
            .iter()
            .flat_map(|c| {
                let b = TangentBasis::with_axis(&c.normal, &reference_axis(&c.normal)).unwrap();
                let a = std::f64::consts::PI / 8.0;
                let t1 = b.t1 * a.cos() + b.t2 * a.sin();
                primitive_wrenches(c, &t1, mu, &com, length)
            })
            .collect();
        let q1 = ferrari_canny_wrenches(&wrenches).unwrap().epsilon;
        assert!(
            !matches!(s.status, WrenchStatus::SolverFailed(_)),
            "solver failed"
        );
        // Near the boundary of closure both answers are numerically zero; skip those.
        if q1 > 1e-4 {
            assert!(s.j < 1e-7, "Q1 = {q1} but J = {}", s.j);
            closure += 1;
        } else if s.j > 1e-4 {
            assert_eq!(q1, 0.0, "J = {} but Q1 = {q1}", s.j);
            open += 1;
        } else {
            borderline += 1;
        }
    }
    assert!(
        closure >= 20 && open >= 20,
        "closure {closure}, open {open}, borderline {borderline}"
    );
    assert!(borderline <= 40, "too many borderline cases: {borderline}");
}

#[test]
fn certificate_accepts_a_balanced_grasp_and_names_what_fails() {
    use dexgrasp::wrench::certificate::{certify_wrench, WrenchTolerances};
    let com = Point3::origin();
    let ring = |tilt: Real| -> Vec<Contact> {
        (0..3)
            .map(|k| {
                let a = std::f64::consts::TAU * k as Real / 3.0;
                let n = Vec3::new(a.cos() * tilt.cos(), a.sin() * tilt.cos(), tilt.sin());
                Contact {
                    point: Point3::from(n * 0.04),
                    normal: n,
                }
            })
            .collect()
    };
    let tol = WrenchTolerances::default();
    let good = certify_wrench(&ring(0.0), &com, &WrenchConfig::dataset(0.04), &tol).unwrap();
    assert!(good.certified(), "{:?}", good.failures);
    assert!(good.q1 > 0.0 && good.force_ratio < 1e-3 && good.torque_ratio < 1e-3);

    // All normals tilted 40° up: no friction force at μ = 0.4 can hold it.
    let bad = certify_wrench(&ring(0.7), &com, &WrenchConfig::dataset(0.04), &tol).unwrap();
    assert!(!bad.certified() && bad.q1 == 0.0);
    assert!(
        bad.failures.iter().any(|f| f.starts_with("J = ")),
        "{:?}",
        bad.failures
    );
    assert!(
        bad.failures.iter().any(|f| f.starts_with("force ratio")),
        "{:?}",
        bad.failures
    );

    // The paper's pyramid never certifies, even where the exact cone would.
    let paper = WrenchConfig {
        friction: FrictionModel::PaperPyramid,
        ..WrenchConfig::dataset(0.04)
    };
    let p = certify_wrench(&ring(0.0), &com, &paper, &tol).unwrap();
    assert!(
        p.failures.iter().any(|f| f.contains("circumscribes")),
        "{:?}",
        p.failures
    );

    // Degenerate input is an error, not a panic.
    let mut nan = ring(0.0);
    nan[1].normal = Vec3::new(Real::NAN, 0.0, 0.0);
    assert!(certify_wrench(&nan, &com, &WrenchConfig::dataset(0.04), &tol).is_err());
    assert!(certify_wrench(&ring(0.0)[..2], &com, &WrenchConfig::dataset(0.04), &tol).is_err());
}
