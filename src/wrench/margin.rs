//! A physical margin for a grasp: the largest external force the contacts can resist in the
//! weakest axis direction ([`disturbance_margin`]), and the balanced squeeze forces a hand should
//! apply, as deep inside the friction cones as possible ([`squeeze_forces`]).
//!
//! J ≤ ε only says the forces can balance. Three contacts on one side of a ball balance through
//! friction alone (every tangential force near μ f_n) and the object squirts out when the
//! fingers close; both quantities here expose that: the margin is near zero and the squeeze
//! forces' cone ratio is near one.
//!
//! # Conventions
//! Contact i: point pᵢ, outward unit normal n̂ᵢ; fᵢ is the force on the object, its normal
//! component f_n,i = −fᵢ·n̂ᵢ ≥ 0 (the finger pushes along −n̂ᵢ) and its tangential part
//! f_t,i = (I − n̂ᵢn̂ᵢᵀ) fᵢ. The exact Coulomb cone is ‖f_t,i‖ ≤ μ f_n,i. Torques are taken
//! about the centre of mass c, rᵢ = pᵢ − c; the torque rows are divided by L = maxᵢ ‖rᵢ‖
//! (1 m if every rᵢ = 0), which changes no solution and makes both problems scale-free.
//!
//! # clarabel
//! Both problems are SOCPs in clarabel's form min qᵀx s.t. Ax + s = b, s ∈ K (P = 0), built once
//! per call (no reuse), default settings except `verbose = false` and gap and feasibility
//! tolerances 1e-9; a reduced-accuracy stop (`AlmostSolved`) is accepted.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::math::{is_finite3, skew, Point3, Real, Vec3};
use crate::wrench::Contact;

/// The six disturbance directions, in the order of [`DisturbanceMargin::per_direction`].
pub const DIRECTIONS: [[Real; 3]; 6] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
];

/// Labels of [`DIRECTIONS`], for reports and JSON.
pub const DIRECTION_LABELS: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

/// A squeeze whose worst cone ratio is at most 1 + this counts as inside the cones (the
/// interior-point solution meets the cones to about clarabel's tolerance, not exactly).
pub const RATIO_TOL: Real = 1e-6;

/// Bad input or a solver failure of [`disturbance_margin`] and [`squeeze_forces`].
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum MarginError {
    /// Balancing forces needs at least two contacts.
    #[error("need at least 2 contacts, got {got}: a grasp margin needs two or more fingers")]
    TooFewContacts {
        /// Contacts given.
        got: usize,
    },
    /// A contact point (index < contact count) or the centre of mass (index = contact count)
    /// has a NaN or infinite coordinate.
    #[error("contact {index}: point is not finite (index = contact count means the centre of mass); pass finite coordinates in metres")]
    NonFinitePoint {
        /// Contact index, or the contact count for the centre of mass.
        index: usize,
    },
    /// A normal is not finite or not of unit length (within 1e-6).
    #[error("contact {index}: normal must be a finite unit vector, got norm {norm}; normalise it")]
    BadNormal {
        /// Contact index.
        index: usize,
        /// The normal's length.
        norm: Real,
    },
    /// μ is not finite and positive.
    #[error("friction coefficient μ = {mu} must be finite and > 0")]
    BadFriction {
        /// The μ given.
        mu: Real,
    },
    /// The total normal force is not finite and positive.
    #[error("total normal force {value} N must be finite and > 0 (e.g. --grip-force 10)")]
    BadTotalNormal {
        /// The value given, newtons.
        value: Real,
    },
    /// clarabel reported the margin problem unbounded; with Σ f_n ≤ 1 it cannot be, so the data
    /// are numerically broken.
    #[error("disturbance margin problem reported unbounded (clarabel {status:?}); the contact data are numerically degenerate")]
    Unbounded {
        /// clarabel's status.
        status: SolverStatus,
    },
    /// No pushing forces balance, even with unlimited friction (e.g. two contacts whose forces
    /// cannot lie on the line through them): the squeeze does not exist.
    #[error("no balanced pushing forces exist at these contacts even with unlimited friction (clarabel {status:?}); the grasp cannot hold the object")]
    NoBalancedForces {
        /// clarabel's status.
        status: SolverStatus,
    },
    /// clarabel refused the problem data.
    #[error("clarabel refused the problem: {0}")]
    Setup(String),
    /// clarabel stopped without a solution.
    #[error("clarabel stopped without a solution: {status:?}")]
    Solver {
        /// clarabel's status.
        status: SolverStatus,
    },
}

/// The disturbance margin of a contact set (see [`disturbance_margin`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DisturbanceMargin {
    /// t*(d) for d in [`DIRECTIONS`] order (+x, −x, +y, −y, +z, −z): the largest force along d,
    /// per newton of total normal force, the contacts resist. Dimensionless, ≥ 0.
    pub per_direction: [Real; 6],
    /// The smallest of the six.
    pub margin: Real,
    /// Index into [`DIRECTIONS`] of the smallest (the first one on ties).
    pub weakest: usize,
}

/// The balanced squeeze of a contact set at a given total normal force (see [`squeeze_forces`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Squeeze {
    /// Forces on the object, world frame, newtons; each points into the object (f·n̂ ≤ 0).
    pub forces: Vec<Vec3>,
    /// ‖f_t,i‖ / (μ f_n,i) per contact: 0 for a pure push, 1 on the cone; 0 for a contact that
    /// carries no force, +∞ for tangential force without normal force.
    pub cone_ratios: Vec<Real>,
    /// The largest of `cone_ratios`.
    pub worst_ratio: Real,
    /// The optimal slack s* of [`squeeze_forces`] (dimensionless, ≤ μ): every contact has
    /// μ f_n,i − ‖f_t,i‖ ≥ s*·total_normal/k; negative when balance needs forces outside the cones.
    pub slack: Real,
    /// Every contact force is inside its cone: `worst_ratio` ≤ 1 + [`RATIO_TOL`].
    pub feasible: bool,
}

/// The weakest-direction disturbance margin of a grasp, per newton of total normal force.
///
/// # Math
/// For each d ∈ {±x̂, ±ŷ, ±ẑ}:
///
/// t*(d) = max t over f₁…f_k, t subject to
/// Σ fᵢ + t·d = 0, Σ (pᵢ − c) × fᵢ = 0 (the disturbance t·d acts through c),
/// ‖f_t,i‖ ≤ μ f_n,i (exact Coulomb cone, f_n,i = −fᵢ·n̂ᵢ), Σᵢ f_n,i ≤ 1.
///
/// f = 0, t = 0 is feasible, so t* ≥ 0; ‖fᵢ‖ ≤ √(1 + μ²) f_n,i bounds t* ≤ √(1 + μ²). The six
/// problems share no variables; they are stacked block-diagonally into one SOCP maximising
/// Σ_d t_d, whose optimum is the six optima. Each block: 3k + 1 unknowns; rows 6 zero-cone
/// (force, torque/L), 1 nonnegative (b − Σ f_n ≥ 0 with b = 1), k SOC₄ cones
/// s = (μ f_n,i, f_t,i). Values below 0 from solver round-off are reported as 0.
///
/// `margin` = min_d t*(d). A pure push from an opposite finger gives t = 1; a direction resisted
/// only by friction gives at most μ.
///
/// # Errors
/// Fewer than 2 contacts, non-finite points or centre of mass, non-unit normals, μ not finite
/// and positive, or a solver failure.
pub fn disturbance_margin(
    contacts: &[Contact],
    com: &Point3,
    mu: Real,
) -> Result<DisturbanceMargin, MarginError> {
    validate(contacts, com, mu)?;
    let k = contacts.len();
    let arms = arms(contacts, com);
    let nb = 3 * k + 1;
    let rows_per = 7 + 4 * k;
    let mut a = Triplets::default();
    let mut b = Vec::with_capacity(6 * rows_per);
    let mut cones = Vec::with_capacity(6 * (2 + k));
    let mut q = vec![0.0; 6 * nb];
    for (blk, d) in DIRECTIONS.iter().enumerate() {
        let (r0, o) = (blk * rows_per, blk * nb);
        balance_rows(&mut a, r0, o, &arms);
        for (ax, &da) in d.iter().enumerate() {
            if da != 0.0 {
                a.push(r0 + ax, o + 3 * k, da);
            }
        }
        // Σ f_n ≤ 1: −n̂ᵢ·fᵢ summed, s = 1 − Σ f_n ≥ 0.
        for (i, c) in contacts.iter().enumerate() {
            for ax in 0..3 {
                a.push(r0 + 6, o + 3 * i + ax, -c.normal[ax]);
            }
        }
        cone_rows(&mut a, r0 + 7, o, contacts, mu, None);
        b.extend(std::iter::repeat_n(0.0, 6));
        b.push(1.0);
        b.extend(std::iter::repeat_n(0.0, 4 * k));
        cones.push(SupportedConeT::ZeroConeT(6));
        cones.push(SupportedConeT::NonnegativeConeT(1));
        cones.extend((0..k).map(|_| SupportedConeT::SecondOrderConeT(4)));
        q[o + 3 * k] = -1.0;
    }
    let x = solve(
        a,
        (6 * rows_per, 6 * nb),
        &q,
        &b,
        &cones,
        |status| match status {
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                MarginError::Unbounded { status }
            }
            s => MarginError::Solver { status: s },
        },
    )?;
    let per_direction: [Real; 6] = std::array::from_fn(|blk| x[blk * nb + 3 * k].max(0.0));
    let weakest = (0..6).fold(0, |w, i| {
        if per_direction[i] < per_direction[w] {
            i
        } else {
            w
        }
    });
    Ok(DisturbanceMargin {
        per_direction,
        margin: per_direction[weakest],
        weakest,
    })
}

/// The balanced internal forces a hand should apply at `total_normal` newtons, as deep inside
/// the friction cones as possible.
///
/// # Math
/// With k contacts and N = `total_normal`:
///
/// max s over f₁…f_k, s subject to Σ fᵢ = 0, Σ (pᵢ − c) × fᵢ = 0, Σᵢ f_n,i = N, f_n,i ≥ 0,
/// ‖f_t,i‖ ≤ μ f_n,i − s·N/k.
///
/// s* is the smallest friction slack μ f_n,i − ‖f_t,i‖ in units of the mean normal force N/k:
/// scale-free (solved at N = 1, forces multiplied by N), s* ≤ μ (sum the cone rows), and
/// s* = μ exactly when pure normal pushes balance with equal shares (then f_t = 0,
/// f_n,i = N/k). For contacts that are symmetric under a rotation about c (e.g. three at 120°
/// on a cone of latitude), the optimum is the symmetric one and its cone ratio is the minimum
/// over all balanced forces of the worst ratio ‖f_t‖/(μ f_n). s may be negative: then the
/// balance needs forces outside the cones and the result has `feasible = false` (Ok).
///
/// One SOCP: 3k + 1 unknowns; rows 7 zero-cone (force, torque/L, Σ f_n = 1), k nonnegative
/// (f_n,i ≥ 0), k SOC₄ cones s = (μ f_n,i − s/k, f_t,i).
///
/// # Errors
/// As [`disturbance_margin`], plus `total_normal` not finite and positive, and
/// [`MarginError::NoBalancedForces`] when no pushing forces balance even with unlimited
/// friction (clarabel: primal infeasible).
pub fn squeeze_forces(
    contacts: &[Contact],
    com: &Point3,
    mu: Real,
    total_normal: Real,
) -> Result<Squeeze, MarginError> {
    validate(contacts, com, mu)?;
    if !(total_normal.is_finite() && total_normal > 0.0) {
        return Err(MarginError::BadTotalNormal {
            value: total_normal,
        });
    }
    let k = contacts.len();
    let arms = arms(contacts, com);
    let n = 3 * k + 1;
    let mut a = Triplets::default();
    balance_rows(&mut a, 0, 0, &arms);
    for (i, c) in contacts.iter().enumerate() {
        for ax in 0..3 {
            // Row 6: Σ f_n = 1 (zero cone, b = 1). Row 7 + i: s = f_n,i ≥ 0.
            a.push(6, 3 * i + ax, -c.normal[ax]);
            a.push(7 + i, 3 * i + ax, c.normal[ax]);
        }
    }
    cone_rows(&mut a, 7 + k, 0, contacts, mu, Some(1.0 / k as Real));
    let m = 7 + 5 * k;
    let mut b = vec![0.0; m];
    b[6] = 1.0;
    let mut cones = vec![
        SupportedConeT::ZeroConeT(7),
        SupportedConeT::NonnegativeConeT(k),
    ];
    cones.extend((0..k).map(|_| SupportedConeT::SecondOrderConeT(4)));
    let mut q = vec![0.0; n];
    q[3 * k] = -1.0;
    let x = solve(a, (m, n), &q, &b, &cones, |status| match status {
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            MarginError::NoBalancedForces { status }
        }
        s => MarginError::Solver { status: s },
    })?;
    let forces: Vec<Vec3> = (0..k)
        .map(|i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]) * total_normal)
        .collect();
    let cone_ratios: Vec<Real> = contacts
        .iter()
        .zip(&forces)
        .map(|(c, f)| cone_ratio(f, &c.normal, mu, total_normal))
        .collect();
    let worst_ratio = cone_ratios.iter().copied().fold(0.0, Real::max);
    Ok(Squeeze {
        forces,
        cone_ratios,
        worst_ratio,
        slack: x[3 * k],
        feasible: worst_ratio <= 1.0 + RATIO_TOL,
    })
}

/// ‖f_t‖ / (μ f_n); a contact with f_n ≤ 1e-12·N counts as unloaded (0) unless it carries
/// tangential force (+∞).
fn cone_ratio(f: &Vec3, n: &Vec3, mu: Real, total: Real) -> Real {
    let fn_ = -f.dot(n);
    let ft = (f + n * fn_).norm();
    let tiny = 1e-12 * total;
    if fn_ > tiny {
        ft / (mu * fn_)
    } else if ft <= tiny {
        0.0
    } else {
        Real::INFINITY
    }
}

fn validate(contacts: &[Contact], com: &Point3, mu: Real) -> Result<(), MarginError> {
    if contacts.len() < 2 {
        return Err(MarginError::TooFewContacts {
            got: contacts.len(),
        });
    }
    if !(mu.is_finite() && mu > 0.0) {
        return Err(MarginError::BadFriction { mu });
    }
    if !is_finite3(&com.coords) {
        return Err(MarginError::NonFinitePoint {
            index: contacts.len(),
        });
    }
    for (index, c) in contacts.iter().enumerate() {
        if !is_finite3(&c.point.coords) {
            return Err(MarginError::NonFinitePoint { index });
        }
        let norm = c.normal.norm();
        if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-6) {
            return Err(MarginError::BadNormal { index, norm });
        }
    }
    Ok(())
}

/// rᵢ / L with L = maxᵢ ‖rᵢ‖ (1 m when all arms vanish): the torque rows in units that make the
/// problem independent of the object's size.
fn arms(contacts: &[Contact], com: &Point3) -> Vec<Vec3> {
    let r: Vec<Vec3> = contacts.iter().map(|c| c.point - com).collect();
    let l = r.iter().map(|v| v.norm()).fold(0.0, Real::max);
    let l = if l > 0.0 { l } else { 1.0 };
    r.into_iter().map(|v| v / l).collect()
}

/// Rows r0..r0+6: Σ fᵢ (three rows) and Σ [rᵢ/L]× fᵢ (three rows), forces at column o + 3i.
fn balance_rows(a: &mut Triplets, r0: usize, o: usize, arms: &[Vec3]) {
    for (i, arm) in arms.iter().enumerate() {
        let s = skew(arm);
        for ax in 0..3 {
            a.push(r0 + ax, o + 3 * i + ax, 1.0);
            for col in 0..3 {
                if s[(ax, col)] != 0.0 {
                    a.push(r0 + 3 + ax, o + 3 * i + col, s[(ax, col)]);
                }
            }
        }
    }
}

/// Contact i's SOC₄ at rows r0 + 4i: s = b − Ax = (−μ n̂ᵢ·fᵢ − w·s_var, (I − n̂ᵢn̂ᵢᵀ) fᵢ) with
/// b = 0, so A = (μ n̂ᵢᵀ | w ; −(I − n̂ᵢn̂ᵢᵀ)); `slack` = Some(w) adds the slack column 3k.
fn cone_rows(
    a: &mut Triplets,
    r0: usize,
    o: usize,
    contacts: &[Contact],
    mu: Real,
    slack: Option<Real>,
) {
    let k = contacts.len();
    for (i, c) in contacts.iter().enumerate() {
        let n = c.normal;
        let r = r0 + 4 * i;
        for col in 0..3 {
            a.push(r, o + 3 * i + col, mu * n[col]);
            for row in 0..3 {
                let proj = Real::from(u8::from(row == col)) - n[row] * n[col];
                a.push(r + 1 + row, o + 3 * i + col, -proj);
            }
        }
        if let Some(w) = slack {
            a.push(r, o + 3 * k, w);
        }
    }
}

/// Sparse matrix entries (row, column, value); repeated entries add.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<Real>,
}

impl Triplets {
    fn push(&mut self, row: usize, col: usize, val: Real) {
        self.rows.push(row);
        self.cols.push(col);
        self.vals.push(val);
    }
}

/// clarabel's defaults with `verbose = false` and gap and feasibility tolerances 1e-9 (module
/// docs), for this module's SOCPs and [`crate::wrench::balance`]'s.
pub(crate) fn tight_settings() -> DefaultSettings<Real> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-9,
        tol_gap_rel: 1e-9,
        tol_feas: 1e-9,
        ..DefaultSettings::default()
    }
}

/// Solves min qᵀx s.t. Ax + s = b, s ∈ cones (P = 0); Ok(x) when clarabel reports Solved, else
/// `on_status(status)`; a refused setup is [`MarginError::Setup`].
fn solve(
    a: Triplets,
    (m, n): (usize, usize),
    q: &[Real],
    b: &[Real],
    cones: &[SupportedConeT<Real>],
    on_status: impl Fn(SolverStatus) -> MarginError,
) -> Result<Vec<Real>, MarginError> {
    let a = CscMatrix::new_from_triplets(m, n, a.rows, a.cols, a.vals);
    let p = CscMatrix::zeros((n, n));
    let mut solver = DefaultSolver::new(&p, q, &a, b, cones, tight_settings())
        .map_err(|e| MarginError::Setup(e.to_string()))?;
    solver.solve();
    match solver.solution.status {
        // A degenerate but solvable set (e.g. pushes exactly through the centre of mass) can
        // stall short of 1e-9; clarabel's reduced tolerances (about 1e-5 relative) are far
        // finer than any threshold applied to these figures.
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(solver.solution.x.clone()),
        s => Err(on_status(s)),
    }
}
