//! Disturbance margin and squeeze forces ([`dexgrasp::wrench::margin`]) against closed forms,
//! a per-contact upper bound, and an independent generator-form LP with inscribed and
//! circumscribed pyramids that must bracket the circular-cone answer.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::wrench::margin::{
    disturbance_margin, squeeze_forces, MarginError, Squeeze, DIRECTIONS,
};
use dexgrasp::wrench::metrics::tangent_basis;
use dexgrasp::wrench::Contact;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

const SQRT3: Real = 1.732_050_807_568_877_2;

/// Contacts on a sphere of radius `r` about `centre`, at polar angle `polar` (radians, from +z)
/// and the given azimuths (degrees); normals radial.
fn ring(r: Real, centre: Vec3, polar: Real, azimuths_deg: &[Real]) -> Vec<Contact> {
    azimuths_deg
        .iter()
        .map(|a| {
            let a = a.to_radians();
            let n = Vec3::new(polar.sin() * a.cos(), polar.sin() * a.sin(), polar.cos());
            Contact {
                point: Point3::from(centre + n * r),
                normal: n,
            }
        })
        .collect()
}

fn equator(r: Real) -> Vec<Contact> {
    ring(r, Vec3::zeros(), PI / 2.0, &[0.0, 120.0, 240.0])
}

fn assert_close(got: &[Real], want: &[Real], tol: Real) {
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol, "direction {i}: got {g}, want {w}");
    }
}

#[test]
fn antipodal_pair_closed_forms() {
    // Along ±x one finger pushes straight (t = 1); along y or z both fingers give friction
    // μ f_n with f_n = ½ each (the torque needs equal tangential forces): t = μ.
    for (r, centre) in [(1.0, Vec3::zeros()), (0.05, Vec3::new(0.3, -0.2, 0.7))] {
        for mu in [0.3, 0.5] {
            let contacts = [
                Contact {
                    point: Point3::from(centre + Vec3::x() * r),
                    normal: Vec3::x(),
                },
                Contact {
                    point: Point3::from(centre - Vec3::x() * r),
                    normal: -Vec3::x(),
                },
            ];
            let m = disturbance_margin(&contacts, &Point3::from(centre), mu).unwrap();
            assert_close(&m.per_direction, &[1.0, 1.0, mu, mu, mu, mu], 1e-6);
            assert!((m.margin - mu).abs() <= 1e-6);
            assert!((2..6).contains(&m.weakest), "weakest {}", m.weakest);
        }
    }
}

#[test]
fn equator_120_closed_forms() {
    // Normals at 0°, 120°, 240°, μ = 0.3.
    // +x: the 0° finger pushes straight, the others' best x-push per newton is
    //     −½ + μ√3/2 < 1: t = 1.
    // −x: fingers at 120° and 240° with a = ½ each and friction ∓μa (torques cancel):
    //     t = (1 + √3μ)/2.
    // ±y (mirror images): fingers at 0° (a₁) and at 240°/120° (a₂) with friction w on the
    //     second and −w on the first (torque); x-balance a₁ = a₂/2 − w√3/2, |w| ≤ μa₁ binds:
    //     w = μa₂/(2 + √3μ), t = (√3/2·a₂ + 3w/2) with a₁ + a₂ = 1: t = (1 + √3μ)/(√3 + μ).
    // ±z: friction only, t = μ Σ a = μ.
    let mu = 0.3;
    let ty = (1.0 + SQRT3 * mu) / (SQRT3 + mu);
    let want = [1.0, (1.0 + SQRT3 * mu) / 2.0, ty, ty, mu, mu];
    for r in [1.0, 0.04] {
        let m = disturbance_margin(&equator(r), &Point3::origin(), mu).unwrap();
        assert_close(&m.per_direction, &want, 1e-6);
        assert!((m.margin - mu).abs() <= 1e-6);
    }
}

/// A regular tetrahedron resting on a face, pressed at the centroids of its three upper faces.
/// Each inward push has a downward component of 1/3 per newton (the face normals meet at
/// cos = −1/3), and friction can lift by at most μ·√(1 − 1/9) = μ·2√2/3 per newton, so along
/// −z (towards the table) t* = 2√2/3·μ − 1/3: zero up to μ = 1/(2√2) ≈ 0.354, where force
/// closure starts, and 0.01 (the certificate's default margin) only from μ ≈ 0.364. It is the
/// weakest direction; below the threshold only +z (into the faces) is resisted at all.
#[test]
fn tetrahedron_on_its_upper_faces_has_the_friction_slack_as_margin() {
    let a = 0.09;
    let r = a / SQRT3;
    let h = a * (2.0 / 3.0 as Real).sqrt();
    let base: Vec<Vec3> = [0.0, 120.0, 240.0]
        .iter()
        .map(|d: &Real| Vec3::new(r * d.to_radians().cos(), r * d.to_radians().sin(), 0.0))
        .collect();
    let apex = Vec3::new(0.0, 0.0, h);
    let com = Point3::new(0.0, 0.0, h / 4.0);
    let contacts: Vec<Contact> = (0..3)
        .map(|k| {
            let (p, q) = (base[k], base[(k + 1) % 3]);
            let centroid = (p + q + apex) / 3.0;
            let mut n = (q - p).cross(&(apex - p)).normalize();
            if n.dot(&(centroid - com.coords)) < 0.0 {
                n = -n;
            }
            Contact {
                point: Point3::from(centroid),
                normal: n,
            }
        })
        .collect();
    let slack = |mu: Real| (2.0 * (2.0 as Real).sqrt() / 3.0 * mu - 1.0 / 3.0).max(0.0);
    for mu in [0.34, 0.36, 0.37, 0.4, 0.5] {
        let m = disturbance_margin(&contacts, &com, mu).unwrap();
        assert!(
            (m.per_direction[5] - slack(mu)).abs() <= 1e-5,
            "μ {mu}: −z resists {} per newton, want {}",
            m.per_direction[5],
            slack(mu)
        );
        assert!(
            (m.margin - slack(mu)).abs() <= 1e-5,
            "μ {mu}: margin {}",
            m.margin
        );
        // Below the threshold no internal forces balance, so nothing but a push into the
        // faces (+z) is resisted.
        let closure = mu > 1.0 / (2.0 * (2.0 as Real).sqrt());
        assert!(
            m.per_direction[..4].iter().all(|&t| if closure {
                t >= m.margin - 1e-9
            } else {
                t < 1e-6
            }) && m.per_direction[4] > 0.1,
            "μ {mu}: {:?}",
            m.per_direction
        );
    }
    // The smallest μ at which the default margin of 0.01 can be met.
    let mu_min = (1.0 / 3.0 + 0.01) / (2.0 * (2.0 as Real).sqrt() / 3.0);
    assert!((mu_min - 0.3642).abs() < 1e-4, "{mu_min}");
}

#[test]
fn one_sided_contacts_have_a_small_margin() {
    // The failure: three fingers on the upper cap (polar angle α = 75°) balance only
    // through friction (ft/fn = cot α = 0.268 of μ = 0.3). Pushing the object down (−z), each
    // finger's best upward force per newton is μ sin α − cos α: the margin is ≈ 0.031.
    let mu = 0.3;
    let alpha = 75.0_f64.to_radians();
    let cap = ring(0.04, Vec3::zeros(), alpha, &[0.0, 120.0, 240.0]);
    let m = disturbance_margin(&cap, &Point3::origin(), mu).unwrap();
    let down = mu * alpha.sin() - alpha.cos();
    let up = mu * alpha.sin() + alpha.cos();
    assert!((m.per_direction[5] - down).abs() <= 1e-6, "{m:?}");
    assert!((m.per_direction[4] - up).abs() <= 1e-6, "{m:?}");
    assert!(m.margin < 0.05, "{m:?}");
    assert_eq!(m.weakest, 5);
    let spread = disturbance_margin(&equator(0.04), &Point3::origin(), mu).unwrap();
    assert!(spread.margin >= 0.2, "{spread:?}");
    // The squeeze on the cap sits at the analytic ratio cot α / μ (symmetric optimum).
    let s = squeeze_forces(&cap, &Point3::origin(), mu, 10.0).unwrap();
    assert!(
        (s.worst_ratio - alpha.cos() / alpha.sin() / mu).abs() <= 1e-6,
        "{s:?}"
    );
    assert!(s.feasible);
}

/// max over contacts of the best push along −d per newton, d·n̂ + μ√(1 − (d·n̂)²), or 0 when
/// every contact's is negative. Since Σ f_n ≤ 1, t*(d) cannot exceed it.
fn per_contact_bound(contacts: &[Contact], d: &Vec3, mu: Real) -> Real {
    contacts
        .iter()
        .map(|c| {
            let dn = d.dot(&c.normal);
            dn + mu * (1.0 - dn * dn).max(0.0).sqrt()
        })
        .fold(0.0, Real::max)
}

/// t*(d) with each cone replaced by the pyramid spanned by `faces` edges
/// −n̂ + μ_e (cos θⱼ t̂₁ + sin θⱼ t̂₂), fᵢ = Σⱼ λᵢⱼ eᵢⱼ, λ ≥ 0, f_n,i = Σⱼ λᵢⱼ: an LP in
/// generator form (unlike the module's SOCP), torques unscaled.
fn pyramid_margin(
    contacts: &[Contact],
    com: &Point3,
    mu_edge: Real,
    faces: usize,
    d: &Vec3,
) -> Real {
    let k = contacts.len();
    let nl = k * faces;
    let n = nl + 1;
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for (i, c) in contacts.iter().enumerate() {
        let (t1, t2) = tangent_basis(&c.normal);
        let r = c.point - com;
        for j in 0..faces {
            let th = TAU * j as Real / faces as Real;
            let e = -c.normal + mu_edge * (th.cos() * t1 + th.sin() * t2);
            let tau = r.cross(&e);
            let col = i * faces + j;
            for ax in 0..3 {
                rows.extend([ax, 3 + ax]);
                cols.extend([col, col]);
                vals.extend([e[ax], tau[ax]]);
            }
            // Σ λ ≤ 1 (row 6) and λ ≥ 0 (row 7 + col: s = λ).
            rows.extend([6, 7 + col]);
            cols.extend([col, col]);
            vals.extend([1.0, -1.0]);
        }
    }
    for ax in 0..3 {
        rows.push(ax);
        cols.push(nl);
        vals.push(d[ax]);
    }
    let m = 7 + nl;
    let a = CscMatrix::new_from_triplets(m, n, rows, cols, vals);
    let mut b = vec![0.0; m];
    b[6] = 1.0;
    let mut q = vec![0.0; n];
    q[nl] = -1.0;
    let cones = [
        SupportedConeT::ZeroConeT(6),
        SupportedConeT::NonnegativeConeT(1 + nl),
    ];
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        ..DefaultSettings::default()
    };
    let mut s = DefaultSolver::new(&CscMatrix::zeros((n, n)), &q, &a, &b, &cones, settings)
        .expect("valid LP");
    s.solve();
    assert_eq!(s.solution.status, SolverStatus::Solved);
    s.solution.x[nl]
}

fn random_contacts(rng: &mut ChaCha8Rng, k: usize) -> (Vec<Contact>, Point3) {
    let ax = Vec3::new(0.05, 0.04, 0.08);
    let contacts = (0..k)
        .map(|_| {
            let z: Real = rng.random_range(-1.0..1.0);
            let (th, ph) = (z.acos(), rng.random_range(0.0..TAU));
            let p = Vec3::new(
                ax.x * th.sin() * ph.cos(),
                ax.y * th.sin() * ph.sin(),
                ax.z * th.cos(),
            );
            let n = p.component_div(&ax.component_mul(&ax)).normalize();
            Contact {
                point: Point3::from(p),
                normal: n,
            }
        })
        .collect();
    let com = Point3::new(
        rng.random_range(-0.01..0.01),
        rng.random_range(-0.01..0.01),
        rng.random_range(-0.01..0.01),
    );
    (contacts, com)
}

#[test]
fn circular_margin_lies_between_inscribed_and_circumscribed_pyramids() {
    let faces = 32;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut positive = 0;
    for trial in 0..40 {
        let k = 2 + trial % 4;
        let mu: Real = rng.random_range(0.2..0.8);
        let (contacts, com) = random_contacts(&mut rng, k);
        let m = disturbance_margin(&contacts, &com, mu).unwrap();
        for (di, d) in DIRECTIONS.iter().enumerate() {
            let d = Vec3::new(d[0], d[1], d[2]);
            let t = m.per_direction[di];
            let inner = pyramid_margin(&contacts, &com, mu, faces, &d).max(0.0);
            let outer = pyramid_margin(&contacts, &com, mu / (PI / faces as Real).cos(), faces, &d);
            assert!(
                inner - 1e-7 <= t && t <= outer + 1e-7,
                "trial {trial} dir {di}: inscribed {inner} ≤ circular {t} ≤ circumscribed {outer}"
            );
            assert!(t <= per_contact_bound(&contacts, &d, mu) + 1e-7);
            positive += usize::from(t > 1e-3);
        }
        let min = m
            .per_direction
            .iter()
            .copied()
            .fold(Real::INFINITY, Real::min);
        assert_eq!(m.margin, min);
        assert_eq!(m.per_direction[m.weakest], min);
    }
    // Non-vacuous: many directions are actually resisted.
    assert!(positive > 40, "only {positive} positive directions");
}

fn assert_squeeze_valid(contacts: &[Contact], com: &Point3, mu: Real, total: Real, s: &Squeeze) {
    let net_f: Vec3 = s.forces.iter().sum();
    let net_t: Vec3 = contacts
        .iter()
        .zip(&s.forces)
        .map(|(c, f)| (c.point - com).cross(f))
        .sum();
    let lmax = contacts
        .iter()
        .map(|c| (c.point - com).norm())
        .fold(0.0, Real::max);
    assert!(net_f.norm() <= 1e-6 * total, "net force {net_f}");
    assert!(net_t.norm() <= 1e-6 * total * lmax, "net torque {net_t}");
    let fn_sum: Real = contacts
        .iter()
        .zip(&s.forces)
        .map(|(c, f)| -f.dot(&c.normal))
        .sum();
    assert!((fn_sum - total).abs() <= 1e-9 * total, "Σ f_n {fn_sum}");
    for (c, f) in contacts.iter().zip(&s.forces) {
        let fn_ = -f.dot(&c.normal);
        assert!(fn_ >= -1e-9 * total, "pulling contact {fn_}");
        if s.feasible {
            let ft = (f + c.normal * fn_).norm();
            assert!(ft <= mu * fn_ * (1.0 + 1e-6) + 1e-9 * total);
        }
    }
    assert!(s.slack <= mu + 1e-9);
}

#[test]
fn squeeze_on_the_equator_is_pure_normal() {
    let (mu, total) = (0.3, 10.0);
    let contacts = equator(0.03);
    let s = squeeze_forces(&contacts, &Point3::origin(), mu, total).unwrap();
    assert_squeeze_valid(&contacts, &Point3::origin(), mu, total, &s);
    assert!(s.worst_ratio <= 1e-6, "{s:?}");
    assert!((s.slack - mu).abs() <= 1e-6);
    assert!(s.feasible);
    for (c, f) in contacts.iter().zip(&s.forces) {
        assert!((f + c.normal * (total / 3.0)).norm() <= 1e-6 * total, "{f}");
    }
}

#[test]
fn squeeze_ratio_matches_analytic_minimum() {
    // Polar cap at α: symmetric forces need ft/fn = cot α. At α = 80° (cot = 0.176) it is
    // inside μ = 0.3; at α = 70° (cot = 0.364) it is not: Ok with feasible = false.
    let mu = 0.3;
    for (deg, feasible) in [(80.0_f64, true), (70.0, false)] {
        let a = deg.to_radians();
        let contacts = ring(0.05, Vec3::new(0.1, 0.0, 0.0), a, &[10.0, 130.0, 250.0]);
        let com = Point3::new(0.1, 0.0, 0.0);
        let s = squeeze_forces(&contacts, &com, mu, 10.0).unwrap();
        assert_squeeze_valid(&contacts, &com, mu, 10.0, &s);
        assert!(
            (s.worst_ratio - a.cos() / a.sin() / mu).abs() <= 1e-6,
            "{deg}: {s:?}"
        );
        assert_eq!(s.feasible, feasible);
    }
    // Two contacts at (1,0,0) and (0,1,0), normals +x and +y: forces must lie along the line
    // through them, so each has f_n = f_t = N/2: ratio 1/μ exactly.
    let two = [
        Contact {
            point: Point3::new(1.0, 0.0, 0.0),
            normal: Vec3::x(),
        },
        Contact {
            point: Point3::new(0.0, 1.0, 0.0),
            normal: Vec3::y(),
        },
    ];
    let s = squeeze_forces(&two, &Point3::origin(), mu, 4.0).unwrap();
    assert_squeeze_valid(&two, &Point3::origin(), mu, 4.0, &s);
    assert!((s.worst_ratio - 1.0 / mu).abs() <= 1e-6, "{s:?}");
    assert!(!s.feasible);
}

#[test]
fn squeeze_on_random_contacts_balances() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut feasible = 0;
    for trial in 0..30 {
        let k = 3 + trial % 3;
        let mu: Real = rng.random_range(0.3..1.0);
        let total: Real = rng.random_range(1.0..20.0);
        let (contacts, com) = random_contacts(&mut rng, k);
        match squeeze_forces(&contacts, &com, mu, total) {
            Ok(s) => {
                assert_squeeze_valid(&contacts, &com, mu, total, &s);
                feasible += usize::from(s.feasible);
            }
            Err(MarginError::NoBalancedForces { .. }) => {}
            Err(e) => panic!("trial {trial}: {e}"),
        }
    }
    assert!(feasible >= 5, "only {feasible} feasible squeezes");
}

#[test]
fn no_balanced_forces_is_an_error() {
    // Both normals +x on the two ends of a diameter: balance along x needs one finger to pull.
    let c = [
        Contact {
            point: Point3::new(1.0, 0.0, 0.0),
            normal: Vec3::x(),
        },
        Contact {
            point: Point3::new(-1.0, 0.0, 0.0),
            normal: Vec3::x(),
        },
    ];
    assert!(matches!(
        squeeze_forces(&c, &Point3::origin(), 0.5, 10.0),
        Err(MarginError::NoBalancedForces { .. })
    ));
}

#[test]
fn bad_input_is_a_typed_error() {
    let com = Point3::origin();
    let good = equator(0.03);
    let m = |c: &[Contact], com: &Point3, mu: Real| disturbance_margin(c, com, mu).unwrap_err();
    let s = |c: &[Contact], mu: Real, n: Real| squeeze_forces(c, &com, mu, n).unwrap_err();
    assert_eq!(
        m(&good[..1], &com, 0.3),
        MarginError::TooFewContacts { got: 1 }
    );
    assert_eq!(s(&[], 0.3, 1.0), MarginError::TooFewContacts { got: 0 });
    for mu in [0.0, -0.1, Real::NAN, Real::INFINITY] {
        assert!(matches!(
            m(&good, &com, mu),
            MarginError::BadFriction { .. }
        ));
    }
    for n in [0.0, -1.0, Real::NAN, Real::INFINITY] {
        assert!(matches!(
            s(&good, 0.3, n),
            MarginError::BadTotalNormal { .. }
        ));
    }
    assert_eq!(
        m(&good, &Point3::new(Real::NAN, 0.0, 0.0), 0.3),
        MarginError::NonFinitePoint { index: 3 }
    );
    let mut bad = good.clone();
    bad[1].point.y = Real::INFINITY;
    assert_eq!(m(&bad, &com, 0.3), MarginError::NonFinitePoint { index: 1 });
    for normal in [
        Vec3::zeros(),
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(Real::NAN, 0.0, 0.0),
    ] {
        let mut bad = good.clone();
        bad[2].normal = normal;
        assert!(matches!(
            s(&bad, 0.3, 1.0),
            MarginError::BadNormal { index: 2, .. }
        ));
    }
}

/// The forces and margin a `grasps.json` states, checked from the file alone: the stated
/// forces are a balanced squeeze (Σf = 0, Στ = 0 about the centre of mass) at the grip force,
/// inside the file's friction cone; and for each of ±x, ±y, ±z (−z being gravity's direction)
/// an independent inscribed-pyramid LP finds contact forces at the stated contacts that resist
/// a load of `disturbance_margin × grip_force` with no more normal force than the grip.
#[test]
fn grasps_json_forces_balance_and_resist_the_stated_margin_in_every_direction() {
    use dexgrasp::geometry::object::Object;
    use dexgrasp::grasp::Scene;
    use dexgrasp::hand::HandModel;
    use dexgrasp::optimisation::RefineConfig;
    use dexgrasp::pipeline::refine_contacts::{run, RefineContactsConfig};
    let model = HandModel::allegro_right();
    let can = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let half = 0.5 * (0.0999 + 0.002);
    let pose = dexgrasp::math::Iso3::from_parts(
        Vec3::new(0.0, 0.0, half).into(),
        dexgrasp::math::UnitQuat::from_scaled_axis(Vec3::x() * std::f64::consts::FRAC_PI_2),
    );
    let scene = Scene::new(&model, &can, pose);
    let ring = |offset: Real| -> Vec<Point3> {
        [0.0, 120.0, 240.0]
            .iter()
            .map(|d: &Real| {
                let t = (d + offset).to_radians();
                can.com + Vec3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin())
            })
            .collect()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    let config = RefineContactsConfig {
        placements: vec![ring(0.0), ring(40.0), ring(200.0)],
        body_to_world: pose,
        bilevel: true,
        refine: RefineConfig::default(),
        out: out.clone(),
    };
    let report = run(&scene, &config, |_, _| {}).unwrap();
    assert!(report.certified() >= 2, "{:?}", report.attempts);
    let file = dexgrasp::grasp::json::read(&out).unwrap();
    let grip = file.grip_force.expect("the file states its grip force");
    let mu = file.friction;
    let com = scene.com_world;
    let mut checked = 0;
    for g in file.grasps.iter().filter(|g| g.certified) {
        let contacts: Vec<Contact> = g
            .contacts
            .iter()
            .map(|c| Contact {
                point: Point3::from(c.point),
                normal: Vec3::from(c.normal),
            })
            .collect();
        let forces: Vec<Vec3> = g.contacts.iter().map(|c| Vec3::from(c.force)).collect();
        let total: Vec3 = forces.iter().sum();
        let torque: Vec3 = contacts
            .iter()
            .zip(&forces)
            .map(|(c, f)| (c.point - com).cross(f))
            .sum();
        let normal: Real = contacts
            .iter()
            .zip(&forces)
            .map(|(c, f)| -f.dot(&c.normal))
            .sum();
        assert!(total.norm() < 1e-6 * grip, "{total}");
        assert!(torque.norm() < 1e-6 * grip * 0.05, "{torque}");
        assert!((normal - grip).abs() < 1e-9 * grip, "{normal}");
        for (c, f) in contacts.iter().zip(&forces) {
            let f_n = -f.dot(&c.normal);
            let f_t = (f + c.normal * f_n).norm();
            assert!(f_t <= mu * f_n * (1.0 + 1e-6), "{f_t} > {mu}·{f_n}");
        }
        let margin = g
            .metrics
            .disturbance_margin
            .expect("the file states a margin");
        assert!(margin > 0.0);
        for d in DIRECTIONS.iter().map(|d| Vec3::new(d[0], d[1], d[2])) {
            // The inscribed 32-face pyramid lies within cos(π/32) of the cone.
            let resisted = pyramid_margin(&contacts, &com, mu, 32, &d);
            assert!(
                resisted * grip >= (PI / 32.0).cos() * margin * grip - 1e-6,
                "along {d}: resists {} N < stated {} N",
                resisted * grip,
                margin * grip
            );
        }
        checked += 1;
    }
    assert!(checked >= 2);
}
