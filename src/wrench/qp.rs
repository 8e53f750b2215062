//! Eq. (5): J(q), the lower-level wrench QP, solved with clarabel, with a reusable solver.
//!
//! J = min over f₁…f_k of ‖Σ fᵢ‖² + ‖Σ (pᵢ − c) × fᵢ‖² / L²
//! subject to −fᵢ·n̂ᵢ ≥ f_min and fᵢ in the friction model's cone (Eq. 1 or its variants).
//!
//! # Deviation
//! - pᵢ is the contact point on the object surface, not the fingertip centre the paper uses;
//!   taking torques at the tip centres ignores the r·n̂ lever arm of a tip of radius r.
//! - The torque term is divided by the characteristic length L (`torque_length`), so that
//!   J is in N² throughout and one tolerance means the same on every object. The paper's
//!   Eq. (5) is the case L = 1 m with torques about the origin; we take them about c.
//! - Besides the paper's circumscribed pyramid, the exact circular cone and inscribed pyramids
//!   are offered; only those two certify (see [`crate::wrench::cone::certify_friction`]).
//!
//! # Math
//! - Unknowns x = (f₁, …, f_k) ∈ R^{3k}, newtons. `G = [I … I; [r₁]×/L … [r_k]×/L]` (6 × 3k)
//!   with rᵢ = pᵢ − c, so J = xᵀGᵀGx and clarabel's P = 2GᵀG (dense upper triangle), q = 0.
//! - Rows (Ax + s = b, s ∈ K), per contact i:
//!   n̂ᵢ·fᵢ + s = −f_min, s ≥ 0 (minimum normal force); then either the pyramid faces
//!   (d_k + β μ n̂ᵢ)·fᵢ + s = 0, s ≥ 0, or the basis-free exact cone
//!   s = (−μ n̂ᵢ·fᵢ, (I − n̂ᵢn̂ᵢᵀ) fᵢ) ∈ SOC₄.
//! - Row order: pyramids put contact i's 1 + F rows at i(1 + F); the circular model puts the
//!   k minimum-force rows first, then contact i's SOC₄ at k + 4i. [`WrenchSolution::duals`]
//!   follows this order.
//!
//! # clarabel settings
//! `presolve_enable = false` and `input_sparse_dropzeros = false` (needed by `update_P`,
//! `update_A`, `update_b`), `verbose = false`, `iterative_refinement_enable = false` (the
//! 24-row KKT system is well conditioned after equilibration; refinement cost about 30% of
//! the solve and changed no test result), and the tolerances of [`QpSettings`]
//! (gap and feasibility 1e-8, at most 50 iterations; about 8 are taken).
//! Equilibration stays on: a reused solver keeps the scaling computed at construction.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::math::{is_finite3, skew, Point3, Real, UnitQuat, Vec3};
use crate::wrench::cone::{FaceRow, TangentBasis};
use crate::wrench::gradient::{grad_normal_circular, grad_normal_pyramid, grad_points};
use crate::wrench::{Contact, FrictionModel, WrenchConfig, WrenchError, WrenchSolver};

/// Outcome of one solve of Eq. (5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrenchStatus {
    /// Solved and J ≤ `closure_tol`·f_min²: the contacts balance (wrench closure). With the
    /// circular or an inscribed model this certifies the grasp; with the paper's pyramid it
    /// does not (check the forces with [`crate::wrench::cone::certify_friction`]).
    Closure,
    /// Solved and J > `closure_tol`·f_min²: no balancing forces; J and ∇J are valid.
    NoClosure,
    /// The solver stopped without a solution; J, forces and gradients are not reliable.
    SolverFailed(SolverStatus),
}

/// The solution of Eq. (5) with its envelope-theorem gradient.
#[derive(Clone, Debug, PartialEq)]
pub struct WrenchSolution {
    /// J = ‖Σ fᵢ‖² + ‖Σ (pᵢ − c) × fᵢ‖² / L², in N², evaluated at the returned forces.
    pub j: Real,
    /// The optimal finger forces fᵢ on the object, newtons.
    pub forces: Vec<Vec3>,
    /// Closure, no closure, or solver failure.
    pub status: WrenchStatus,
    /// The backend's status: clarabel's own, or the dense solver's in clarabel's terms
    /// ([`crate::wrench::dense`]).
    pub solver_status: SolverStatus,
    /// Interior-point iterations taken.
    pub iterations: u32,
    /// Wall time of the backend's solve alone (clarabel's `solve()` or the dense interior-point
    /// iteration; no data update, no gradient), seconds.
    pub solve_time_s: Real,
    /// Σ fᵢ, newtons.
    pub net_force: Vec3,
    /// Σ (pᵢ − c) × fᵢ, newton-metres (not divided by L).
    pub net_torque: Vec3,
    /// The duals z, in the row order of the module docs (both backends).
    pub duals: Vec<Real>,
    /// ∂J/∂f_min = Σ (duals of the minimum-force rows) = 2J/f_min, in N.
    pub dj_df_min: Real,
    /// ∇_{pᵢ}J = (2/L²) fᵢ × τ, N²/m.
    pub grad_points: Vec<Vec3>,
    /// ∇_{n̂ᵢ}J on the unit sphere (tangent to it), N².
    pub grad_normals: Vec<Vec3>,
    /// ∇_c J = −Σ ∇_{pᵢ}J, N²/m.
    pub grad_com: Vec3,
    /// Reference axis of each contact's tangent basis (pyramids); empty for the circular cone.
    /// Pass them to [`WrenchSolver::solve_with_axes`] to keep the pyramid's orientation fixed.
    pub reference_axes: Vec<Vec3>,
}

impl WrenchSolution {
    /// True for [`WrenchStatus::Closure`].
    pub fn is_closure(&self) -> bool {
        self.status == WrenchStatus::Closure
    }
}

/// Solver tolerances and limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings {
    /// Closure threshold on J / f_min² (dimensionless).
    pub closure_tol: Real,
    /// clarabel's `tol_gap_abs`, `tol_gap_rel` and `tol_feas`.
    pub tol: Real,
    /// clarabel's `max_iter`.
    pub max_iter: u32,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            closure_tol: 1e-6,
            tol: 1e-8,
            max_iter: 50,
        }
    }
}

impl QpSettings {
    fn clarabel(&self) -> DefaultSettings<Real> {
        DefaultSettings {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.max_iter,
            tol_gap_abs: self.tol,
            tol_gap_rel: self.tol,
            tol_feas: self.tol,
            iterative_refinement_enable: false,
            ..DefaultSettings::default()
        }
    }
}

/// A reusable [`WrenchSolver`] for Eq. (5) with clarabel: built once for a contact count and
/// friction model, then re-solved for new contacts with clarabel's `update_P` / `update_A` /
/// `update_b`.
///
/// # Example
/// Three fingers at 120° around a cylinder of radius 3 cm balance (J ≈ 0, closure); three
/// on one side cannot cancel their net push (J > 0).
/// ```
/// use dexgrasp::math::{Point3, Vec3};
/// use dexgrasp::wrench::qp::WrenchQp;
/// use dexgrasp::wrench::{Contact, WrenchConfig, WrenchSolver};
///
/// let ring = |degrees: [f64; 3]| -> Vec<Contact> {
///     degrees
///         .iter()
///         .map(|d| {
///             let n = Vec3::new(d.to_radians().cos(), d.to_radians().sin(), 0.0);
///             Contact { point: Point3::from(n * 0.03), normal: n }
///         })
///         .collect()
/// };
/// let com = Point3::origin();
/// let mut qp = WrenchQp::new(3, WrenchConfig::refinement(0.03))?; // μ = 0.3, f_min = 1 N
///
/// let balanced = qp.solve(&ring([0.0, 120.0, 240.0]), &com)?;
/// assert!(balanced.is_closure() && balanced.j < 1e-9);
/// for (f, c) in balanced.forces.iter().zip(ring([0.0, 120.0, 240.0])) {
///     assert!(f.dot(&c.normal) <= -1.0 + 1e-6); // each finger pushes in with ≥ f_min
/// }
///
/// let one_sided = qp.solve(&ring([0.0, 20.0, 40.0]), &com)?;
/// assert!(!one_sided.is_closure() && one_sided.j > 1.0);
/// # Ok::<(), dexgrasp::wrench::WrenchError>(())
/// ```
pub struct WrenchQp {
    config: WrenchConfig,
    settings: QpSettings,
    k: usize,
    faces: Vec<FaceRow>,
    solver: DefaultSolver<Real>,
    p_vals: Vec<Real>,
    a_vals: Vec<Real>,
    b: Vec<Real>,
    b_dirty: bool,
    bases: Vec<TangentBasis>,
}

impl WrenchQp {
    /// A solver for `k` ≥ 3 contacts, equilibrated on a reference grasp (k contacts evenly
    /// spaced on a circle of radius L, normals radial).
    pub fn new(k: usize, config: WrenchConfig) -> Result<Self, WrenchError> {
        Self::with_settings(k, config, QpSettings::default())
    }

    /// [`WrenchQp::new`] with explicit [`QpSettings`].
    pub fn with_settings(
        k: usize,
        config: WrenchConfig,
        settings: QpSettings,
    ) -> Result<Self, WrenchError> {
        if k < 3 {
            return Err(WrenchError::TooFewContacts { got: k });
        }
        let contacts = reference_contacts(k, config.torque_length);
        Self::build(&contacts, &Point3::origin(), None, config, settings)
    }

    /// A solver equilibrated on these contacts (the first solve of a one-shot call).
    pub fn for_contacts(
        contacts: &[Contact],
        com: &Point3,
        config: WrenchConfig,
        settings: QpSettings,
    ) -> Result<Self, WrenchError> {
        Self::build(contacts, com, None, config, settings)
    }

    fn build(
        contacts: &[Contact],
        com: &Point3,
        axes: Option<&[Vec3]>,
        config: WrenchConfig,
        settings: QpSettings,
    ) -> Result<Self, WrenchError> {
        validate_config(&config)?;
        let k = contacts.len();
        if k < 3 {
            return Err(WrenchError::TooFewContacts { got: k });
        }
        let faces = config.friction.face_rows();
        let rows_per = rows_per_contact(&config.friction, faces.len());
        let m = k * rows_per;
        let n = 3 * k;
        let mut p_vals = vec![0.0; n * (n + 1) / 2];
        let mut a_vals = vec![0.0; n * rows_per];
        let mut bases = Vec::new();
        fill(
            &config,
            &faces,
            contacts,
            com,
            axes,
            &mut p_vals,
            &mut a_vals,
            &mut bases,
        )?;
        let b = rhs(&config, k, faces.len());
        let p = CscMatrix::new(n, n, p_colptr(n), p_rowval(n), p_vals.clone());
        let a = CscMatrix::new(
            m,
            n,
            (0..=n).map(|j| j * rows_per).collect(),
            a_rowval(&config.friction, k, faces.len()),
            a_vals.clone(),
        );
        let cones = cones(&config.friction, k, faces.len());
        let solver = DefaultSolver::new(&p, &vec![0.0; n], &a, &b, &cones, settings.clarabel())
            .map_err(|e| WrenchError::Solver(e.to_string()))?;
        Ok(Self {
            config,
            settings,
            k,
            faces,
            solver,
            p_vals,
            a_vals,
            b,
            b_dirty: false,
            bases,
        })
    }

    fn solve_inner(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: Option<&[Vec3]>,
    ) -> Result<WrenchSolution, WrenchError> {
        check_counts(self.k, contacts, axes)?;
        fill(
            &self.config,
            &self.faces,
            contacts,
            com,
            axes,
            &mut self.p_vals,
            &mut self.a_vals,
            &mut self.bases,
        )?;
        let err = |e: clarabel::solver::DataUpdateError| WrenchError::Solver(e.to_string());
        self.solver.update_P(&self.p_vals).map_err(err)?;
        self.solver.update_A(&self.a_vals).map_err(err)?;
        if self.b_dirty {
            self.solver.update_b(&self.b).map_err(err)?;
            self.b_dirty = false;
        }
        Ok(self.solve_loaded(contacts, com))
    }

    fn solve_loaded(&mut self, contacts: &[Contact], com: &Point3) -> WrenchSolution {
        let t0 = std::time::Instant::now();
        self.solver.solve();
        let solve_time_s = t0.elapsed().as_secs_f64();
        let sol = &self.solver.solution;
        assemble(
            &self.config,
            &self.settings,
            &self.faces,
            &self.bases,
            contacts,
            com,
            RawSolve {
                x: &sol.x,
                z: &sol.z,
                solver_status: sol.status,
                iterations: sol.iterations,
                solve_time_s,
            },
        )
    }
}

impl WrenchSolver for WrenchQp {
    fn config(&self) -> &WrenchConfig {
        &self.config
    }

    fn contact_count(&self) -> usize {
        self.k
    }

    fn set_config(&mut self, config: WrenchConfig) -> Result<(), WrenchError> {
        validate_config(&config)?;
        if config.friction != self.config.friction {
            *self = Self::with_settings(self.k, config, self.settings)?;
        } else {
            self.config = config;
            self.b = rhs(&config, self.k, self.faces.len());
            self.b_dirty = true;
        }
        Ok(())
    }

    fn solve(&mut self, contacts: &[Contact], com: &Point3) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, None)
    }

    fn solve_with_axes(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: &[Vec3],
    ) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, Some(axes))
    }
}

/// A backend's raw result: forces x = (f₁, …, f_k) and duals z in the row order of the module
/// docs, with its status, iterations and solve time.
pub(crate) struct RawSolve<'a> {
    pub(crate) x: &'a [Real],
    pub(crate) z: &'a [Real],
    pub(crate) solver_status: SolverStatus,
    pub(crate) iterations: u32,
    pub(crate) solve_time_s: Real,
}

/// J, net wrench, envelope gradients and status from a backend's raw result.
pub(crate) fn assemble(
    cfg: &WrenchConfig,
    settings: &QpSettings,
    faces: &[FaceRow],
    bases: &[TangentBasis],
    contacts: &[Contact],
    com: &Point3,
    raw: RawSolve<'_>,
) -> WrenchSolution {
    let k = contacts.len();
    let x = raw.x;
    let forces: Vec<Vec3> = (0..k)
        .map(|i| Vec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]))
        .collect();
    let net_force: Vec3 = forces.iter().sum();
    let net_torque: Vec3 = contacts
        .iter()
        .zip(&forces)
        .map(|(c, f)| (c.point - com).cross(f))
        .sum();
    let l = cfg.torque_length;
    let j = net_force.norm_squared() + net_torque.norm_squared() / (l * l);
    let (grad_points, grad_com) = grad_points(&forces, &net_torque, l);
    let z = raw.z;
    let nf = faces.len();
    let mut dj_df_min = 0.0;
    let grad_normals: Vec<Vec3> = (0..k)
        .map(|i| {
            let n = contacts[i].normal;
            if cfg.friction == FrictionModel::Circular {
                let zs = [
                    z[k + 4 * i],
                    z[k + 4 * i + 1],
                    z[k + 4 * i + 2],
                    z[k + 4 * i + 3],
                ];
                dj_df_min += z[i];
                grad_normal_circular(&n, &forces[i], cfg.mu, z[i], &zs)
            } else {
                let base = i * (1 + nf);
                dj_df_min += z[base];
                grad_normal_pyramid(
                    &n,
                    &forces[i],
                    cfg.mu,
                    z[base],
                    &z[base + 1..base + 1 + nf],
                    faces,
                    &bases[i],
                )
            }
        })
        .collect();
    let solver_status = raw.solver_status;
    let status = match solver_status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            if j <= settings.closure_tol * cfg.f_min * cfg.f_min {
                WrenchStatus::Closure
            } else {
                WrenchStatus::NoClosure
            }
        }
        s => WrenchStatus::SolverFailed(s),
    };
    WrenchSolution {
        j,
        forces,
        status,
        solver_status,
        iterations: raw.iterations,
        solve_time_s: raw.solve_time_s,
        net_force,
        net_torque,
        duals: z.to_vec(),
        dj_df_min,
        grad_points,
        grad_normals,
        grad_com,
        reference_axes: bases.iter().map(|b| b.axis).collect(),
    }
}

/// Checks that a solver built for `k` contacts got `k` contacts, and as many axes.
pub(crate) fn check_counts(
    k: usize,
    contacts: &[Contact],
    axes: Option<&[Vec3]>,
) -> Result<(), WrenchError> {
    if contacts.len() != k {
        return Err(WrenchError::ContactCountMismatch {
            expected: k,
            got: contacts.len(),
        });
    }
    match axes {
        Some(a) if a.len() != contacts.len() => Err(WrenchError::DimensionMismatch(format!(
            "{} reference axes for {} contacts",
            a.len(),
            contacts.len()
        ))),
        _ => Ok(()),
    }
}

/// Eq. (5) in one call: builds a solver on these contacts (setup included) and solves once.
pub fn solve_wrench(
    contacts: &[Contact],
    com: &Point3,
    config: &WrenchConfig,
) -> Result<WrenchSolution, WrenchError> {
    let mut qp = WrenchQp::for_contacts(contacts, com, *config, QpSettings::default())?;
    Ok(qp.solve_loaded(contacts, com))
}

pub(crate) fn validate_config(c: &WrenchConfig) -> Result<(), WrenchError> {
    let positive = |name: &'static str, value: Real| {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(WrenchError::BadParameter { name, value })
        }
    };
    positive("mu", c.mu)?;
    positive("f_min", c.f_min)?;
    positive("torque_length", c.torque_length)?;
    if let FrictionModel::InscribedPyramid { faces } = c.friction {
        if faces < 3 {
            return Err(WrenchError::BadParameter {
                name: "faces",
                value: faces as Real,
            });
        }
    }
    Ok(())
}

pub(crate) fn validate_contacts(
    contacts: &[Contact],
    com: &Point3,
    l: Real,
) -> Result<(), WrenchError> {
    if !is_finite3(&com.coords) {
        return Err(WrenchError::NonFinitePoint {
            index: contacts.len(),
        });
    }
    for (i, c) in contacts.iter().enumerate() {
        if !is_finite3(&c.point.coords) {
            return Err(WrenchError::NonFinitePoint { index: i });
        }
        let norm = c.normal.norm();
        if !norm.is_finite() || (norm - 1.0).abs() > 1e-6 {
            return Err(WrenchError::BadNormal { index: i, norm });
        }
    }
    for i in 0..contacts.len() {
        for j in i + 1..contacts.len() {
            if (contacts[i].point - contacts[j].point).norm() <= 1e-9 * l {
                return Err(WrenchError::CoincidentPoints { i, j });
            }
        }
    }
    Ok(())
}

fn rows_per_contact(model: &FrictionModel, faces: usize) -> usize {
    match model {
        FrictionModel::Circular => 5,
        _ => 1 + faces,
    }
}

fn cones(model: &FrictionModel, k: usize, faces: usize) -> Vec<SupportedConeT<Real>> {
    match model {
        FrictionModel::Circular => std::iter::once(SupportedConeT::NonnegativeConeT(k))
            .chain((0..k).map(|_| SupportedConeT::SecondOrderConeT(4)))
            .collect(),
        _ => vec![SupportedConeT::NonnegativeConeT(k * (1 + faces))],
    }
}

fn rhs(c: &WrenchConfig, k: usize, faces: usize) -> Vec<Real> {
    let mut b = vec![0.0; k * rows_per_contact(&c.friction, faces)];
    for i in 0..k {
        let row = match c.friction {
            FrictionModel::Circular => i,
            _ => i * (1 + faces),
        };
        b[row] = -c.f_min;
    }
    b
}

fn p_colptr(n: usize) -> Vec<usize> {
    (0..=n).map(|j| j * (j + 1) / 2).collect()
}

fn p_rowval(n: usize) -> Vec<usize> {
    (0..n).flat_map(|j| 0..=j).collect()
}

fn a_rowval(model: &FrictionModel, k: usize, faces: usize) -> Vec<usize> {
    let mut rows = Vec::new();
    for i in 0..k {
        for _ in 0..3 {
            match model {
                FrictionModel::Circular => {
                    rows.push(i);
                    rows.extend(k + 4 * i..k + 4 * i + 4);
                }
                _ => rows.extend(i * (1 + faces)..(i + 1) * (1 + faces)),
            }
        }
    }
    rows
}

/// Validates the contacts and writes P's upper triangle and A's values (column-major, the
/// patterns of `p_rowval` and `a_rowval`) and the pyramids' bases.
#[allow(clippy::too_many_arguments)]
fn fill(
    cfg: &WrenchConfig,
    faces: &[FaceRow],
    contacts: &[Contact],
    com: &Point3,
    axes: Option<&[Vec3]>,
    p_vals: &mut [Real],
    a_vals: &mut [Real],
    bases: &mut Vec<TangentBasis>,
) -> Result<(), WrenchError> {
    let l = cfg.torque_length;
    validate_contacts(contacts, com, l)?;
    let k = contacts.len();
    let s: Vec<_> = contacts
        .iter()
        .map(|c| skew(&((c.point - com) / l)))
        .collect();
    // P = 2GᵀG: block (a, b) is 2(I − S_a S_b) with S = [r]×/L.
    let mut idx = 0;
    for col in 0..3 * k {
        let (bj, dj) = (col / 3, col % 3);
        for row in 0..=col {
            let (bi, di) = (row / 3, row % 3);
            let delta = if di == dj { 1.0 } else { 0.0 };
            let ss = s[bi].row(di).dot(&s[bj].column(dj).transpose());
            p_vals[idx] = 2.0 * (delta - ss);
            idx += 1;
        }
    }
    bases.clear();
    let mut idx = 0;
    for (i, c) in contacts.iter().enumerate() {
        let n = c.normal;
        match cfg.friction {
            FrictionModel::Circular => {
                for d in 0..3 {
                    a_vals[idx] = n[d];
                    a_vals[idx + 1] = cfg.mu * n[d];
                    for r in 0..3 {
                        let delta = if r == d { 1.0 } else { 0.0 };
                        a_vals[idx + 2 + r] = -(delta - n[r] * n[d]);
                    }
                    idx += 5;
                }
            }
            _ => {
                let basis = match axes {
                    Some(a) => TangentBasis::with_axis(&n, &a[i]),
                    None => TangentBasis::new(&n),
                }
                .ok_or(WrenchError::BadReferenceAxis { index: i })?;
                let rows: Vec<Vec3> = faces.iter().map(|f| f.row(&n, &basis, cfg.mu)).collect();
                for d in 0..3 {
                    a_vals[idx] = n[d];
                    for (r, row) in rows.iter().enumerate() {
                        a_vals[idx + 1 + r] = row[d];
                    }
                    idx += 1 + faces.len();
                }
                bases.push(basis);
            }
        }
    }
    Ok(())
}

/// k contacts evenly spaced on a circle of radius L in a tilted plane, normals radial.
pub(crate) fn reference_contacts(k: usize, l: Real) -> Vec<Contact> {
    let rot = UnitQuat::from_scaled_axis(Vec3::new(0.3, 0.5, 0.2));
    (0..k)
        .map(|i| {
            let th = 2.0 * std::f64::consts::PI * i as Real / k as Real;
            let n = rot * Vec3::new(th.cos(), th.sin(), 0.0);
            Contact {
                point: Point3::from(n * l.abs().max(Real::MIN_POSITIVE)),
                normal: n,
            }
        })
        .collect()
}
