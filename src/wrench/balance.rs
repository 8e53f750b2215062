//! The least friction at which contacts on a surface can balance at all
//! ([`friction_floor`]): a necessary condition for any grasp, over every placement at once.
//!
//! # Math
//! A contact with outward unit normal n̂ᵢ pushes with a force fᵢ ≠ 0 in the cone Cᵢ of
//! half-angle α = atan μ about the inward normal uᵢ = −n̂ᵢ. If a unit direction d has
//! uᵢ·d > sin α for every i, the angle between any f ∈ Cᵢ and d is below ∠(uᵢ, d) + α < π/2,
//! so every cone lies in the open half-space d·f > 0 and Σ fᵢ = 0 has no solution: not for
//! three fingers, not for any number, wherever on the surface they press (stage 2 of the
//! dataset's pruning applies the same witness to one triple). With
//!
//! ```text
//!   t* = max_{‖d‖ ≤ 1} minᵢ uᵢ·d,
//! ```
//!
//! no contacts on the surface balance below μ* = t*/√(1 − t*²) (sin α < t*), and μ* = 0 when
//! t* ≤ 0. A positive combination of the normals (a patch normal averaged over a surface
//! patch, an edge's blend) keeps u·d ≥ t* for t* ≥ 0, since ‖Σ aₖuₖ‖ ≤ Σ aₖ; so μ* bounds
//! the contacts a certificate measures as well. A regular tetrahedron resting on a face,
//! pressed on its three upper faces: uᵢ·(−ẑ) = 1/3 for all three, μ* = 1/(2√2) ≈ 0.354.
//!
//! The same witness bounds the disturbance margin ([`crate::wrench::margin`]: the largest
//! force t resisted along each axis e, Σ fᵢ = −t·e, per unit Σ f_n,i ≤ 1). With t = minᵢ uᵢ·d
//! ≥ 0 at a unit d, each contact gives d·fᵢ ≥ f_n,i (t − μ√(1 − t²)) (its tangential part
//! reaches at most √(1 − (uᵢ·d)²) ≤ √(1 − t²) along d), so −t_e (d·e) ≥ −(μ√(1 − t²) − t)
//! and, over the axis e with the largest d·e = ‖d‖_∞,
//!
//! ```text
//!   margin ≤ max(0, μ√(1 − t²) − t) / ‖d‖_∞,
//! ```
//!
//! which reaches a margin m only from μ = (t + m‖d‖_∞)/√(1 − t²). The tetrahedron:
//! margin ≤ 2√2/3·μ − 1/3, and 0.01 needs μ ≥ 0.364. Both bounds are evaluated at the
//! returned direction itself, so they hold whatever the solver's accuracy.
//!
//! t* is the SOCP max t s.t. uᵢ·d − t ≥ 0 (every i), (1, d) in the second-order cone, solved
//! with clarabel (min −t in its form Ax + s = b, s ∈ K, P = 0; default settings except
//! `verbose = false`, gap and feasibility tolerances 1e-9).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::math::{Real, Vec3};
use crate::wrench::margin::tight_settings;

/// [`FrictionFloor::excludes`] rules a friction out only beyond this round-off allowance (the
/// bounds are measured at the returned direction, so the solver's accuracy does not enter).
pub const FLOOR_TOL: Real = 1e-6;

/// The result of [`friction_floor`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrictionFloor {
    /// μ*: below it no contacts on the surface balance (∞ when every normal is the same).
    pub mu: Real,
    /// t* = max over unit d of minᵢ uᵢ·d, uᵢ the inward normals.
    pub support: Real,
    /// The d attaining t*: every inward normal lies within acos t* of it.
    pub direction: Vec3,
}

impl FrictionFloor {
    /// ‖d‖_∞ of the witness direction: the largest d·e over the six axis directions e.
    fn axis_reach(&self) -> Real {
        self.direction.amax()
    }

    /// The largest disturbance margin any contacts on the surface can have at friction `mu`
    /// (module docs); +∞ (no bound) where the witness has t < 0.
    pub fn margin_bound(&self, mu: Real) -> Real {
        if self.support < 0.0 {
            return Real::INFINITY;
        }
        let slack = mu * (1.0 - self.support * self.support).max(0.0).sqrt() - self.support;
        slack.max(0.0) / self.axis_reach()
    }

    /// The least friction at which contacts on the surface can balance with a disturbance
    /// margin of `min_margin` (0: balance alone, [`FrictionFloor::mu`]).
    pub fn least_friction(&self, min_margin: Real) -> Real {
        if self.support < 0.0 || min_margin <= 0.0 {
            return self.mu;
        }
        let c = (1.0 - self.support * self.support).max(0.0).sqrt();
        if c == 0.0 {
            return Real::INFINITY;
        }
        (self.support + min_margin * self.axis_reach()) / c
    }

    /// Whether no contacts on the surface can certify at friction `mu` with a margin of at
    /// least `min_margin`: t* exceeds sin(atan μ), or the margin bound stays below
    /// `min_margin`, by more than [`FLOOR_TOL`].
    pub fn excludes(&self, mu: Real, min_margin: Real) -> bool {
        self.support > mu / (1.0 + mu * mu).sqrt() + FLOOR_TOL
            || (min_margin > 0.0 && self.margin_bound(mu) < min_margin - FLOOR_TOL)
    }
}

/// Bad input or a solver failure of [`friction_floor`].
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum BalanceError {
    /// No normals were given.
    #[error("no surface normals: the friction floor needs at least one contact normal")]
    Empty,
    /// A normal is not finite or not of unit length (within 1e-6).
    #[error("normal {index} must be a finite unit vector, got norm {norm}; normalise it")]
    BadNormal {
        /// Its index.
        index: usize,
        /// Its length.
        norm: Real,
    },
    /// clarabel refused the problem or did not solve it.
    #[error("friction floor SOCP: {0}")]
    Solver(String),
}

/// μ* of the outward unit `normals` (module docs): below it no forces pressing on a surface
/// with these normals sum to zero.
pub fn friction_floor(normals: &[Vec3]) -> Result<FrictionFloor, BalanceError> {
    if normals.is_empty() {
        return Err(BalanceError::Empty);
    }
    if let Some((index, n)) = normals
        .iter()
        .enumerate()
        .find(|(_, n)| !(n.iter().all(|c| c.is_finite()) && (n.norm() - 1.0).abs() <= 1e-6))
    {
        return Err(BalanceError::BadNormal {
            index,
            norm: n.norm(),
        });
    }
    // x = (d, t); rows 0..N: s = uᵢ·d − t ≥ 0 with uᵢ = −n̂ᵢ, so A = (n̂ᵢ, 1), b = 0; the
    // last four: s = (1, d) ∈ SOC(4).
    let m = normals.len();
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for (i, n) in normals.iter().enumerate() {
        for (j, &c) in n.iter().enumerate() {
            rows.push(i);
            cols.push(j);
            vals.push(c);
        }
        rows.push(i);
        cols.push(3);
        vals.push(1.0);
    }
    for j in 0..3 {
        rows.push(m + 1 + j);
        cols.push(j);
        vals.push(-1.0);
    }
    let a = CscMatrix::new_from_triplets(m + 4, 4, rows, cols, vals);
    let p = CscMatrix::zeros((4, 4));
    let q = [0.0, 0.0, 0.0, -1.0];
    let mut b = vec![0.0; m + 4];
    b[m] = 1.0;
    let cones = [
        SupportedConeT::NonnegativeConeT(m),
        SupportedConeT::SecondOrderConeT(4),
    ];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, tight_settings())
        .map_err(|e| BalanceError::Solver(e.to_string()))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {}
        s => return Err(BalanceError::Solver(format!("status {s:?}"))),
    }
    let x = &solver.solution.x;
    // t* ≥ 0 (d = 0 is feasible); where it is 0 the solver's d shrinks towards 0 and its
    // direction means nothing.
    let direction = Vec3::new(x[0], x[1], x[2])
        .try_normalize(1e-9)
        .unwrap_or_else(|| -Vec3::z());
    // Measured at the unit direction, so the figure is attained, not the solver's estimate.
    let support = normals
        .iter()
        .map(|n| -n.dot(&direction))
        .fold(Real::INFINITY, Real::min);
    let mu = if support <= 0.0 {
        0.0
    } else if support >= 1.0 {
        Real::INFINITY
    } else {
        support / (1.0 - support * support).sqrt()
    };
    Ok(FrictionFloor {
        mu,
        support,
        direction,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn unit(x: Real, y: Real, z: Real) -> Vec3 {
        Vec3::new(x, y, z).normalize()
    }

    /// The three upper faces of a regular tetrahedron resting on its fourth: each outward
    /// normal rises 1/3 above the horizontal.
    fn tetrahedron_sides() -> Vec<Vec3> {
        let h = (8.0 as Real).sqrt() / 3.0;
        (0..3)
            .map(|k| {
                let a = k as Real * 2.0 * std::f64::consts::PI as Real / 3.0;
                Vec3::new(h * a.cos(), h * a.sin(), 1.0 / 3.0)
            })
            .collect()
    }

    #[test]
    fn a_tetrahedron_on_a_face_balances_from_one_over_two_root_two() {
        let f = friction_floor(&tetrahedron_sides()).unwrap();
        assert!((f.support - 1.0 / 3.0).abs() < 1e-6, "{f:?}");
        assert!(
            (f.mu - 1.0 / (2.0 * (2.0 as Real).sqrt())).abs() < 1e-5,
            "{f:?}"
        );
        assert!(
            (f.direction - Vec3::new(0.0, 0.0, -1.0)).norm() < 1e-4,
            "{f:?}"
        );
        assert!(f.excludes(0.3, 0.0));
        assert!(!f.excludes(0.36, 0.0));
        // The margin bound 2√2/3·μ − 1/3 (the `--min-margin` help's figure).
        let bound = |mu: Real| 2.0 * (2.0 as Real).sqrt() / 3.0 * mu - 1.0 / 3.0;
        for mu in [0.36, 0.4, 0.8] {
            assert!(
                (f.margin_bound(mu) - bound(mu)).abs() < 1e-5,
                "μ {mu}: {f:?}"
            );
        }
        assert!((f.least_friction(0.01) - 0.3641).abs() < 1e-4, "{f:?}");
        assert!(f.excludes(0.36, 0.01) && !f.excludes(0.37, 0.01));
    }

    #[test]
    fn the_margin_bound_holds_for_the_margins_of_actual_contacts() {
        // Contacts on the tetrahedron's three upper faces, at their centroids and elsewhere
        // on them: the disturbance margin of every one stays below the bound.
        use crate::math::Point3;
        use crate::wrench::margin::disturbance_margin;
        use crate::wrench::Contact;
        let sides = tetrahedron_sides();
        let f = friction_floor(&sides).unwrap();
        for (mu, shift) in [(0.4, 0.0), (0.6, 0.0), (0.6, 0.01), (1.0, -0.01)] {
            let contacts: Vec<Contact> = sides
                .iter()
                .enumerate()
                .map(|(k, n)| {
                    // A point on each face plane 2 cm out from the centre of mass.
                    let along = Vec3::z().cross(n).normalize() * if k == 0 { shift } else { 0.0 };
                    Contact {
                        point: Point3::from(n * 0.02 + along),
                        normal: *n,
                    }
                })
                .collect();
            let m = disturbance_margin(&contacts, &Point3::origin(), mu).unwrap();
            assert!(m.margin > 0.0, "μ {mu}: {m:?}");
            assert!(
                m.margin <= f.margin_bound(mu) + 1e-6,
                "μ {mu}: {m:?} > {f:?}"
            );
            if shift == 0.0 {
                // Symmetric about the vertical: the bound is reached.
                assert!(
                    (m.margin - f.margin_bound(mu)).abs() < 1e-4,
                    "μ {mu}: {m:?}"
                );
            }
        }
    }

    #[test]
    fn a_box_seen_from_a_corner_needs_one_over_root_two() {
        // Top and two adjacent sides: every inward normal is 54.7° from (−1, −1, −1)/√3.
        let f = friction_floor(&[Vec3::x(), Vec3::y(), Vec3::z()]).unwrap();
        assert!(
            (f.support - 1.0 / (3.0 as Real).sqrt()).abs() < 1e-6,
            "{f:?}"
        );
        assert!((f.mu - (0.5 as Real).sqrt()).abs() < 1e-5, "{f:?}");
    }

    #[test]
    fn opposed_normals_balance_without_friction_and_one_normal_never() {
        let opposed = friction_floor(&[Vec3::x(), -Vec3::x(), Vec3::z()]).unwrap();
        assert!(opposed.mu < 1e-6, "{opposed:?}");
        assert!(!opposed.excludes(1e-3, 0.0));
        let one = friction_floor(&[Vec3::z(), Vec3::z()]).unwrap();
        assert!(one.mu.is_infinite() && one.excludes(10.0, 0.0), "{one:?}");
    }

    #[test]
    fn the_support_is_the_best_direction_over_many_random_ones() {
        // An independent check of the SOCP: no sampled direction does better than t*, and the
        // returned direction attains it.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let normals: Vec<Vec3> = (0..40)
            .map(|_| {
                unit(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.3..1.0),
                )
            })
            .collect();
        let f = friction_floor(&normals).unwrap();
        let support = |d: &Vec3| {
            normals
                .iter()
                .map(|n| -n.dot(d))
                .fold(Real::INFINITY, Real::min)
        };
        assert!(f.support > 0.0 && f.mu.is_finite(), "{f:?}");
        assert!((support(&f.direction) - f.support).abs() < 1e-9);
        for _ in 0..20_000 {
            let d = unit(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            assert!(support(&d) <= f.support + 1e-6, "{d:?} beats {f:?}");
        }
    }

    #[test]
    fn bad_normals_are_errors() {
        assert_eq!(friction_floor(&[]), Err(BalanceError::Empty));
        assert!(matches!(
            friction_floor(&[Vec3::z(), Vec3::new(0.0, 0.0, 2.0)]),
            Err(BalanceError::BadNormal { index: 1, .. })
        ));
        assert!(matches!(
            friction_floor(&[Vec3::new(Real::NAN, 0.0, 1.0)]),
            Err(BalanceError::BadNormal { index: 0, .. })
        ));
    }
}
