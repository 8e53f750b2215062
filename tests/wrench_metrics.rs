//! §4.5 metrics: Ferrari–Canny ε against brute-force facet enumeration and its invariances,
//! and the force and torque ratios on hand-computed examples.

use dexgrasp::math::{Point3, Real, UnitQuat, Vec3};
use dexgrasp::wrench::metrics::{
    ferrari_canny, ferrari_canny_wrenches, force_ratio, primitive_wrenches, tangent_basis,
    torque_ratio,
};
use dexgrasp::wrench::Contact;
use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::TAU;

mod common;

use common::on_sphere;

/// Three contacts 120° apart on the equator of a sphere of radius `r`.
fn equator(r: Real) -> Vec<Contact> {
    (0..3)
        .map(|k| {
            let a = TAU * k as Real / 3.0 + 0.3;
            on_sphere(r, Vec3::new(a.cos(), a.sin(), 0.0))
        })
        .collect()
}

fn wrenches(
    contacts: &[Contact],
    t1: &[Vec3],
    mu: Real,
    com: &Point3,
    l: Real,
) -> Vec<Vector6<Real>> {
    contacts
        .iter()
        .zip(t1)
        .flat_map(|(c, t)| primitive_wrenches(c, t, mu, com, l))
        .collect()
}

/// Solves the 6×6 system `a x = b` by Gaussian elimination with partial pivoting; `None`
/// when (nearly) singular.
fn solve6(mut a: [[Real; 6]; 6], mut b: [Real; 6]) -> Option<[Real; 6]> {
    for col in 0..6 {
        let piv = (col..6).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-9 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for r in col + 1..6 {
            let f = a[r][col] / a[col][col];
            let pivot_row = a[col];
            for (x, p) in a[r].iter_mut().zip(pivot_row).skip(col) {
                *x -= f * p;
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = [0.0; 6];
    for r in (0..6).rev() {
        let s: Real = (r + 1..6).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

/// Brute force: every hyperplane `a · w = 1` through 6 of the points with all points on the
/// origin's side is a facet plane at distance 1/‖a‖; Q1 is the least (origin interior).
fn brute_force_q1(w: &[Vector6<Real>]) -> Real {
    let m = w.len();
    let mut best = Real::INFINITY;
    let mut idx = [0usize, 1, 2, 3, 4, 5];
    loop {
        let a: [[Real; 6]; 6] = idx.map(|i| std::array::from_fn(|k| w[i][k]));
        if let Some(x) = solve6(a, [1.0; 6]) {
            let x = Vector6::from(x);
            if w.iter().all(|p| p.dot(&x) <= 1.0 + 1e-9) {
                best = best.min(1.0 / x.norm());
            }
        }
        // Next 6-combination in lexicographic order.
        let Some(i) = (0..6).rev().find(|&i| idx[i] < m - 6 + i) else {
            break;
        };
        idx[i] += 1;
        for j in i + 1..6 {
            idx[j] = idx[j - 1] + 1;
        }
    }
    best
}

#[test]
fn equator_grasp_is_in_force_closure_and_matches_brute_force() {
    let contacts = equator(0.04);
    let com = Point3::origin();
    let q = ferrari_canny(&contacts, 0.5, &com, 0.04).expect("valid");
    assert!(q.epsilon > 1e-3, "{q:?}");
    let t1: Vec<Vec3> = contacts
        .iter()
        .map(|c| tangent_basis(&c.normal).0)
        .collect();
    let w = wrenches(&contacts, &t1, 0.5, &com, 0.04);
    let brute = brute_force_q1(&w);
    assert!(
        (q.epsilon - brute).abs() < 1e-9,
        "double description {} vs brute force {brute}",
        q.epsilon
    );
    // The weakest direction is a supporting facet normal at distance ε.
    let u = q.weakest_direction.expect("closure has a facet");
    let support = w.iter().map(|p| p.dot(&u)).fold(Real::MIN, Real::max);
    assert!(
        (support - q.epsilon).abs() < 1e-9,
        "{support} vs {}",
        q.epsilon
    );
}

#[test]
fn normals_in_one_half_space_give_zero() {
    // Paper Fig. 3a: every pair nᵢ · nⱼ > 0; within 30° of +z, μ = 0.5 cannot lift.
    let contacts: Vec<Contact> = (0..3)
        .map(|k| {
            let a = TAU * k as Real / 3.0;
            let s = (30.0 as Real).to_radians().sin();
            on_sphere(
                0.05,
                Vec3::new(s * a.cos(), s * a.sin(), (1.0 - s * s).sqrt()),
            )
        })
        .collect();
    for i in 0..3 {
        for j in 0..3 {
            assert!(contacts[i].normal.dot(&contacts[j].normal) > 0.0);
        }
    }
    let q = ferrari_canny(&contacts, 0.5, &Point3::origin(), 0.05).expect("valid");
    assert_eq!(q.epsilon, 0.0);
    assert!(!q.is_force_closure());
    assert!(q.weakest_direction.is_none());
}

#[test]
fn random_sets_match_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut closed = 0;
    for _ in 0..6 {
        let contacts: Vec<Contact> = (0..3)
            .map(|_| {
                let n = Vec3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                on_sphere(1.0, n)
            })
            .collect();
        let com = Point3::new(0.1, -0.05, 0.02);
        let q = ferrari_canny(&contacts, 0.6, &com, 1.0).expect("valid");
        if q.epsilon > 0.0 {
            closed += 1;
            let t1: Vec<Vec3> = contacts
                .iter()
                .map(|c| tangent_basis(&c.normal).0)
                .collect();
            let brute = brute_force_q1(&wrenches(&contacts, &t1, 0.6, &com, 1.0));
            assert!((q.epsilon - brute).abs() < 1e-9, "{} vs {brute}", q.epsilon);
        }
    }
    assert!(closed >= 1, "no closed sample to compare");
}

#[test]
fn invariant_to_rigid_motion_and_to_scaling_with_l() {
    let contacts = equator(0.05);
    let com = Point3::new(0.003, -0.002, 0.001);
    let t1: Vec<Vec3> = contacts
        .iter()
        .map(|c| tangent_basis(&c.normal).0)
        .collect();
    let base = ferrari_canny_wrenches(&wrenches(&contacts, &t1, 0.4, &com, 0.05))
        .expect("finite")
        .epsilon;
    assert!(base > 0.0);
    // Rotate and translate everything, tangents included: wrenches move by diag(R, R).
    let rot = UnitQuat::from_scaled_axis(Vec3::new(0.4, -1.1, 0.7));
    let shift = Vec3::new(0.3, -0.2, 0.5);
    let moved: Vec<Contact> = contacts
        .iter()
        .map(|c| Contact {
            point: rot * c.point + shift,
            normal: rot * c.normal,
        })
        .collect();
    let moved_t1: Vec<Vec3> = t1.iter().map(|t| rot * t).collect();
    let moved_com = rot * com + shift;
    let q = ferrari_canny_wrenches(&wrenches(&moved, &moved_t1, 0.4, &moved_com, 0.05))
        .expect("finite")
        .epsilon;
    assert!((q - base).abs() < 1e-10, "{q} vs {base}");
    // With the default basis the 8-edge pyramid turns: within 1 − cos(π/8).
    let q = ferrari_canny(&moved, 0.4, &moved_com, 0.05)
        .expect("valid")
        .epsilon;
    assert!((q - base).abs() < 0.08 * base, "{q} vs {base}");
    // Scaling the geometry and L together leaves ε unchanged.
    let s = 3.7;
    let scaled: Vec<Contact> = contacts
        .iter()
        .map(|c| Contact {
            point: Point3::from(c.point.coords * s),
            normal: c.normal,
        })
        .collect();
    let q = ferrari_canny_wrenches(&wrenches(&scaled, &t1, 0.4, &(com * s), 0.05 * s))
        .expect("finite")
        .epsilon;
    assert!((q - base).abs() < 1e-10, "{q} vs {base}");
}

#[test]
fn adding_a_contact_never_decreases_epsilon() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let com = Point3::origin();
    for _ in 0..10 {
        let mut contacts: Vec<Contact> = Vec::new();
        let mut last = 0.0;
        for _ in 0..4 {
            let n = Vec3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            contacts.push(on_sphere(0.05, n));
            let q = ferrari_canny(&contacts, 0.5, &com, 0.05)
                .expect("valid")
                .epsilon;
            assert!(
                q >= last - 1e-12,
                "{q} < {last} with {} contacts",
                contacts.len()
            );
            last = q;
        }
    }
}

#[test]
fn frictionless_closure_needs_balanced_normals() {
    // μ = 0: three equator contacts cannot resist a vertical force.
    let q = ferrari_canny(&equator(0.05), 0.0, &Point3::origin(), 0.05).expect("valid");
    assert_eq!(q.epsilon, 0.0);
}

#[test]
fn force_ratio_hand_examples() {
    // Balanced: three equal forces 120° apart.
    let balanced: Vec<Vec3> = (0..3)
        .map(|k| {
            let a = TAU * k as Real / 3.0;
            Vec3::new(a.cos(), a.sin(), 0.0) * 2.0
        })
        .collect();
    assert!(force_ratio(&balanced) < 1e-15);
    // One-sided: n equal forces sum to n times one, mean is one: ratio n.
    assert!((force_ratio(&[Vec3::x(); 3]) - 3.0).abs() < 1e-15);
    // Orthogonal unit forces: ‖(1, 1, 0)‖ / 1 = √2.
    let r = force_ratio(&[Vec3::x(), Vec3::y()]);
    assert!((r - Real::sqrt(2.0)).abs() < 1e-15);
    // Magnitudes 1 and 3 opposed: ‖−2‖ / 2 = 1.
    assert!((force_ratio(&[Vec3::x(), -3.0 * Vec3::x()]) - 1.0).abs() < 1e-15);
}

#[test]
fn torque_ratio_hand_examples() {
    let at = |x: Real, y: Real| Contact {
        point: Point3::new(x, y, 0.0),
        normal: Vec3::z(),
    };
    let com = Point3::origin();
    // A couple: (1,0,0)×(0,1,0) = (0,0,1) and (−1,0,0)×(0,−1,0) = (0,0,1); ratio 2/1.
    let r = torque_ratio(
        &[at(1.0, 0.0), at(-1.0, 0.0)],
        &[Vec3::y(), -Vec3::y()],
        &com,
    );
    assert!((r - 2.0).abs() < 1e-15, "{r}");
    // Same forces, same sense of turning cancelled: both +y at x = ±1 give ∓… sum zero.
    let r = torque_ratio(
        &[at(1.0, 0.0), at(-1.0, 0.0)],
        &[Vec3::y(), Vec3::y()],
        &com,
    );
    assert!(r < 1e-15, "{r}");
    // Torques (0,0,2) and (0,0,−1): ‖(0,0,1)‖ / 1.5 = 2/3.
    let r = torque_ratio(
        &[at(2.0, 0.0), at(1.0, 0.0)],
        &[Vec3::y(), -Vec3::y()],
        &com,
    );
    assert!((r - 2.0 / 3.0).abs() < 1e-15, "{r}");
    // Normal forces on a sphere pass through c: the torques are rounding noise, ratio ≈ 0.
    let contacts = equator(0.05);
    let forces: Vec<Vec3> = contacts.iter().map(|c| -c.normal).collect();
    assert!(torque_ratio(&contacts, &forces, &com) < 1e-6);
    assert!(force_ratio(&forces) < 1e-15);
}
