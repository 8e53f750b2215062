//! Eq. (5) with a dedicated dense primal–dual interior-point method: the problem of
//! [`crate::wrench::qp`] (same rows, same dual layout, same gradients), without clarabel's
//! sparse LDL and generic cones. clarabel stays the reference ([`crate::wrench::qp::WrenchQp`]).
//!
//! # Math
//! - Normalisation: the solver works with x = f / f_min, so the minimum-force rows read
//!   n̂ᵢ·xᵢ + s = −1. Forces, slacks and duals are multiplied back by f_min (J by f_min²), so
//!   scaling f_min scales the solution exactly.
//! - Problem: min ½xᵀPx s.t. Ax + s = b, s ∈ K, with P = 2GᵀG, G = [I … I; S₁ … S_k],
//!   Sᵢ = [(pᵢ − c)/L]×, so ½xᵀPx = J.
//! - Rows of contact i: the minimum-force row n̂ᵢ·xᵢ + s = −1, s ≥ 0; then
//!   - circular model: s = (−μ n̂ᵢ·xᵢ, t̂₁·xᵢ, t̂₂·xᵢ) ∈ SOC₃ with an orthonormal t̂₁, t̂₂ ⊥ n̂ᵢ.
//!     This is qp.rs's SOC₄ (−μ n̂·x, (I − n̂n̂ᵀ)x) in tangent coordinates; the SOC₃ dual
//!     (z₀, z₁, z₂) maps to the SOC₄ dual (z₀, z₁t̂₁ + z₂t̂₂) with the same Aᵀz and sᵀz, so the
//!     duals follow qp.rs's layout and [`crate::wrench::gradient`] applies unchanged, and
//!     the choice of t̂₁, t̂₂ does not enter the result;
//!   - pyramids: the face rows (d_k + β μ n̂ᵢ)·xᵢ + s = 0, s ≥ 0, of qp.rs.
//! - Optimality: Px + Aᵀz = 0, Ax + s = b, s ∘ z = 0, s, z ∈ K, with the Jordan product
//!   s ∘ z = (sᵀz, s₀z₁ + z₀s₁) on a SOC and elementwise on R₊; e its identity.
//! - Nesterov–Todd scaling W with Wz = W⁻¹s = λ: w = √(s/z) on R₊; on a SOC, W = β(2vvᵀ − Jd),
//!   Jd = diag(1, −1, −1), β = (det s / det z)^¼, v = (w̄ + e)/√(2(w̄₀ + 1)),
//!   w̄ = (s̄ + Jd z̄)/√(2(1 + s̄ᵀz̄)) with s̄ = s/√det s, z̄ = z/√det z (CVXOPT's form);
//!   W⁻¹ = β⁻¹(2 Jd v vᵀ Jd − Jd).
//! - Newton step: P dx + Aᵀdz = −r_x, A dx + ds = −r_z, λ ∘ (W⁻¹ds + W dz) = d_s with
//!   r_x = Px + Aᵀz, r_z = Ax + s − b. With u = λ⧵d_s, v = W⁻¹r_z + u, eliminating ds and dz
//!   leaves the normal equations (P + AᵀW⁻²A) dx = −r_x − AᵀW⁻¹v, then W dz = W⁻¹A dx + v,
//!   W⁻¹ds = u − W dz, ds = −r_z − A dx. The matrix is 3k × 3k and positive definite (each
//!   contact's rows have rank 3 and W⁻² ≻ 0, while P is only PSD); it is factored by Cholesky
//!   with each pivot floored at ε times its diagonal entry. Near the optimum W⁻² spans ~20
//!   orders of magnitude, so the reduced solve alone leaves dz inaccurate; each direction takes
//!   up to two steps of iterative refinement on the full Newton system (residuals of all
//!   three equations, the same factor), skipped once those residuals are below 1e-12.
//! - Mehrotra predictor–corrector: the affine step (d_s = −λ∘λ) gives the longest feasible
//!   step α_a and σ = (1 − α_a)³; the combined step has d_s = −λ∘λ − (W⁻¹ds_a)∘(W dz_a) + σμe,
//!   μ = sᵀz/ν (ν: linear rows plus cones). Steps go 0.99 of the way to the boundary, at most 1.
//! - Start (CVXOPT's coneqp): x solves (P + AᵀA)x = Aᵀb, s = b − Ax and z = −s, each then
//!   shifted along e until its smallest cone eigenvalue is at least 1.
//! - Stop, in normalised units: ‖r_z‖∞ ≤ tol(1 + ‖x‖∞), ‖r_x‖∞ ≤ tol(1 + ‖x‖∞) and
//!   sᵀz ≤ tol·max(1, J) ([`QpSettings::tol`]); `AlmostSolved` when the limit is reached
//!   (or progress stalls) with these holding for √tol. Since J − J* ≤ sᵀz at a feasible
//!   point, J is within tol·max(f_min², J) of the optimum.
//!
//! # Cost
//! No heap allocation in the iteration (workspaces are sized at construction); the result's
//! `Vec`s are the only allocations of a solve. About 8 iterations per solve on random grasps
//! (at most 15 seen), as clarabel.

use clarabel::solver::SolverStatus;

use crate::math::{skew, Mat3, Point3, Real, Vec3};
use crate::wrench::cone::{reference_axis, FaceRow, TangentBasis};
use crate::wrench::qp::{
    assemble, check_counts, validate_config, validate_contacts, QpSettings, RawSolve,
    WrenchSolution,
};
use crate::wrench::{Contact, FrictionModel, WrenchConfig, WrenchError};

/// A reusable dense interior-point solver for Eq. (5) with the same interface and results as
/// [`crate::wrench::qp::WrenchQp`]: built once for a contact count and a configuration, then
/// solved for new contacts without allocation inside the iteration.
///
/// `solver_status` uses clarabel's [`SolverStatus`]: `Solved`, `AlmostSolved`,
/// `MaxIterations`, `InsufficientProgress` or `NumericalError`.
pub struct DenseWrenchQp {
    config: WrenchConfig,
    settings: QpSettings,
    k: usize,
    faces: Vec<FaceRow>,
    bases: Vec<TangentBasis>,
    ipm: Ipm,
    x_out: Vec<Real>,
    z_out: Vec<Real>,
}

impl DenseWrenchQp {
    /// A solver for `k` ≥ 3 contacts with the default [`QpSettings`].
    pub fn new(k: usize, config: WrenchConfig) -> Result<Self, WrenchError> {
        Self::with_settings(k, config, QpSettings::default())
    }

    /// [`DenseWrenchQp::new`] with explicit [`QpSettings`] (`tol` and `max_iter` as in the
    /// module docs, `closure_tol` as for clarabel).
    pub fn with_settings(
        k: usize,
        config: WrenchConfig,
        settings: QpSettings,
    ) -> Result<Self, WrenchError> {
        validate_config(&config)?;
        if k < 3 {
            return Err(WrenchError::TooFewContacts { got: k });
        }
        let faces = config.friction.face_rows();
        let circular = config.friction == FrictionModel::Circular;
        let rows = if circular {
            5 * k
        } else {
            k * (1 + faces.len())
        };
        Ok(Self {
            config,
            settings,
            k,
            ipm: Ipm::new(k, 1 + faces.len(), circular),
            faces,
            bases: Vec::with_capacity(k),
            x_out: vec![0.0; 3 * k],
            z_out: vec![0.0; rows],
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &WrenchConfig {
        &self.config
    }

    /// The number of contacts this solver takes.
    pub fn contact_count(&self) -> usize {
        self.k
    }

    /// Replaces the configuration (any friction model; the workspace is resized when the
    /// model changes).
    pub fn set_config(&mut self, config: WrenchConfig) -> Result<(), WrenchError> {
        validate_config(&config)?;
        if config.friction != self.config.friction {
            *self = Self::with_settings(self.k, config, self.settings)?;
        } else {
            self.config = config;
        }
        Ok(())
    }

    /// Solves Eq. (5) for these contacts about the centre of mass `com`; pyramids take each
    /// reference axis from [`crate::wrench::cone::reference_axis`].
    pub fn solve(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
    ) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, None)
    }

    /// [`DenseWrenchQp::solve`] with a given reference axis per contact (pyramids; ignored by
    /// the circular cone).
    pub fn solve_with_axes(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: &[Vec3],
    ) -> Result<WrenchSolution, WrenchError> {
        self.solve_inner(contacts, com, Some(axes))
    }

    fn solve_inner(
        &mut self,
        contacts: &[Contact],
        com: &Point3,
        axes: Option<&[Vec3]>,
    ) -> Result<WrenchSolution, WrenchError> {
        check_counts(self.k, contacts, axes)?;
        let cfg = self.config;
        validate_contacts(contacts, com, cfg.torque_length)?;
        self.bases.clear();
        if cfg.friction != FrictionModel::Circular {
            for (i, c) in contacts.iter().enumerate() {
                let basis = match axes {
                    Some(a) => TangentBasis::with_axis(&c.normal, &a[i]),
                    None => TangentBasis::new(&c.normal),
                }
                .ok_or(WrenchError::BadReferenceAxis { index: i })?;
                self.bases.push(basis);
            }
        }
        self.ipm.load(&cfg, &self.faces, &self.bases, contacts, com);
        let t0 = std::time::Instant::now();
        let (solver_status, iterations) = self.ipm.run(&self.settings);
        let solve_time_s = t0.elapsed().as_secs_f64();
        self.write_outputs(cfg.f_min);
        Ok(assemble(
            &cfg,
            &self.settings,
            &self.faces,
            &self.bases,
            contacts,
            com,
            RawSolve {
                x: &self.x_out,
                z: &self.z_out,
                solver_status,
                iterations,
                solve_time_s,
            },
        ))
    }

    /// Forces and duals in newtons, duals in qp.rs's row order (SOC₃ duals mapped to SOC₄).
    fn write_outputs(&mut self, f_min: Real) {
        let ipm = &self.ipm;
        let k = self.k;
        for (i, x) in ipm.x.iter().enumerate() {
            for d in 0..3 {
                self.x_out[3 * i + d] = x[d] * f_min;
            }
        }
        if ipm.prob.soc {
            for i in 0..k {
                self.z_out[i] = ipm.z.l[i] * f_min;
                let zc = ipm.z.c[i] * f_min;
                let v = ipm.prob.tangents[i].0 * zc.y + ipm.prob.tangents[i].1 * zc.z;
                self.z_out[k + 4 * i] = zc.x;
                for d in 0..3 {
                    self.z_out[k + 4 * i + 1 + d] = v[d];
                }
            }
        } else {
            for (o, z) in self.z_out.iter_mut().zip(&ipm.z.l) {
                *o = z * f_min;
            }
        }
    }
}

/// Eq. (5) in one call with the dense solver.
pub fn solve_wrench_dense(
    contacts: &[Contact],
    com: &Point3,
    config: &WrenchConfig,
) -> Result<WrenchSolution, WrenchError> {
    DenseWrenchQp::new(contacts.len(), *config)?.solve(contacts, com)
}

/// A vector over the rows: the linear rows (contact-major) and one SOC₃ per contact.
struct Rows {
    l: Vec<Real>,
    c: Vec<Vec3>,
}

impl Rows {
    fn new(nl: usize, nc: usize) -> Self {
        Self {
            l: vec![0.0; nl],
            c: vec![Vec3::zeros(); nc],
        }
    }

    fn dot(&self, o: &Rows) -> Real {
        let l: Real = self.l.iter().zip(&o.l).map(|(a, b)| a * b).sum();
        l + self.c.iter().zip(&o.c).map(|(a, b)| a.dot(b)).sum::<Real>()
    }

    fn norm_inf(&self) -> Real {
        let l = self.l.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        self.c.iter().fold(l, |m, v| m.max(v.amax()))
    }

    /// self += a·o.
    fn axpy(&mut self, a: Real, o: &Rows) {
        for (s, v) in self.l.iter_mut().zip(&o.l) {
            *s += a * v;
        }
        for (s, v) in self.c.iter_mut().zip(&o.c) {
            *s += v * a;
        }
    }

    /// The smallest cone eigenvalue: minᵢ sᵢ on R₊, s₀ − ‖s₁‖ on a SOC.
    fn min_eig(&self) -> Real {
        let l = self.l.iter().fold(Real::INFINITY, |m, &v| m.min(v));
        self.c.iter().fold(l, |m, v| m.min(v.x - v.yz().norm()))
    }

    /// self += a·e.
    fn add_identity(&mut self, a: Real) {
        self.l.iter_mut().for_each(|v| *v += a);
        self.c.iter_mut().for_each(|v| v.x += a);
    }
}

/// One Newton direction with its scaled parts W⁻¹ds and W dz.
struct Step {
    dx: Vec<Vec3>,
    ds: Rows,
    dz: Rows,
    tds: Rows,
    tdz: Rows,
}

impl Step {
    fn new(k: usize, nl: usize, nc: usize) -> Self {
        Self {
            dx: vec![Vec3::zeros(); k],
            ds: Rows::new(nl, nc),
            dz: Rows::new(nl, nc),
            tds: Rows::new(nl, nc),
            tdz: Rows::new(nl, nc),
        }
    }
}

/// At most this many steps of iterative refinement on the full Newton system per direction
/// (one leaves the dual residual above 1e-8 on about 0.1% of random pyramid problems; two on
/// none of 2000).
const REFINE_STEPS: usize = 2;

/// Refinement stops once every residual of the full Newton system is at most this
/// (normalised units; the quantities are O(1)).
const REFINE_BELOW: Real = 1e-12;

/// The problem data in normalised units.
struct Prob {
    k: usize,
    /// Linear rows per contact.
    nl: usize,
    /// Whether each contact has a SOC₃ (the circular model).
    soc: bool,
    /// Sᵢ = [(pᵢ − c)/L]×.
    arms: Vec<Mat3>,
    /// Linear row vectors aᵣ (aᵣ·xᵢ + s = bᵣ), contact-major.
    lin: Vec<Vec3>,
    lin_b: Vec<Real>,
    /// The SOC₃ rows [μ n̂ᵀ; −t̂₁ᵀ; −t̂₂ᵀ] (b = 0).
    cone: Vec<Mat3>,
    /// (t̂₁, t̂₂) per contact, to map the SOC₃ duals back.
    tangents: Vec<(Vec3, Vec3)>,
}

impl Prob {
    /// out = A x.
    fn a_mul(&self, x: &[Vec3], out: &mut Rows) {
        let rows = self.lin.chunks_exact(self.nl);
        for ((o, a), xi) in out.l.chunks_exact_mut(self.nl).zip(rows).zip(x) {
            for (o, a) in o.iter_mut().zip(a) {
                *o = a.dot(xi);
            }
        }
        for ((o, c), xi) in out.c.iter_mut().zip(&self.cone).zip(x) {
            *o = c * xi;
        }
    }

    /// out = Aᵀ y.
    fn at_mul(&self, y: &Rows, out: &mut [Vec3]) {
        for (i, o) in out.iter_mut().enumerate() {
            let mut acc = Vec3::zeros();
            for r in 0..self.nl {
                acc += self.lin[i * self.nl + r] * y.l[i * self.nl + r];
            }
            if self.soc {
                acc += self.cone[i].tr_mul(&y.c[i]);
            }
            *o = acc;
        }
    }

    /// out = P x = 2Gᵀ(Gx): (Px)ᵢ = 2(Σⱼ xⱼ − Sᵢ Σⱼ Sⱼxⱼ).
    fn p_mul(&self, x: &[Vec3], out: &mut [Vec3]) {
        let f: Vec3 = x.iter().sum();
        let t = x
            .iter()
            .zip(&self.arms)
            .fold(Vec3::zeros(), |t, (x, s)| t + s * x);
        for (o, s) in out.iter_mut().zip(&self.arms) {
            *o = (f - s * t) * 2.0;
        }
    }
}

/// The NT scaling: w on R₊, W and W⁻¹ on each SOC, and λ = Wz.
struct Scaling {
    wl: Vec<Real>,
    wc: Vec<Mat3>,
    wci: Vec<Mat3>,
    lam: Rows,
}

impl Scaling {
    /// out = W⁻¹ y.
    fn winv_mul(&self, y: &Rows, out: &mut Rows) {
        for ((o, y), w) in out.l.iter_mut().zip(&y.l).zip(&self.wl) {
            *o = y / w;
        }
        for ((o, y), w) in out.c.iter_mut().zip(&y.c).zip(&self.wci) {
            *o = w * y;
        }
    }

    /// out = W y.
    fn w_mul(&self, y: &Rows, out: &mut Rows) {
        for ((o, y), w) in out.l.iter_mut().zip(&y.l).zip(&self.wl) {
            *o = y * w;
        }
        for ((o, y), w) in out.c.iter_mut().zip(&y.c).zip(&self.wc) {
            *o = w * y;
        }
    }

    /// W = I.
    fn identity(&mut self) {
        self.wl.iter_mut().for_each(|w| *w = 1.0);
        self.wc.iter_mut().for_each(|w| *w = Mat3::identity());
        self.wci.iter_mut().for_each(|w| *w = Mat3::identity());
    }

    /// NT scaling at (s, z); false when either has left the cone's interior.
    fn update(&mut self, s: &Rows, z: &Rows) -> bool {
        for i in 0..s.l.len() {
            let (s, z) = (s.l[i], z.l[i]);
            if !(s > 0.0 && z > 0.0) {
                return false;
            }
            self.wl[i] = (s / z).sqrt();
            self.lam.l[i] = (s * z).sqrt();
        }
        for i in 0..s.c.len() {
            let Some((w, wi)) = soc_nt(&s.c[i], &z.c[i]) else {
                return false;
            };
            self.lam.c[i] = w * z.c[i];
            self.wc[i] = w;
            self.wci[i] = wi;
        }
        true
    }
}

/// Right-hand sides and scratch vectors of one Newton solve.
struct Work {
    bx: Vec<Vec3>,
    bz: Rows,
    bu: Rows,
    u: Rows,
    v: Rows,
    t: Rows,
    tx: Vec<Vec3>,
}

impl Work {
    /// b_x = −r_x, b_z = −r_z, b_u = λ⧵d_s.
    fn load_rhs(&mut self, rx: &[Vec3], rz: &Rows, d_s: &Rows, lam: &Rows) {
        for (b, r) in self.bx.iter_mut().zip(rx) {
            *b = -r;
        }
        for (b, r) in self.bz.l.iter_mut().zip(&rz.l) {
            *b = -r;
        }
        for (b, r) in self.bz.c.iter_mut().zip(&rz.c) {
            *b = -r;
        }
        for ((u, d), l) in self.bu.l.iter_mut().zip(&d_s.l).zip(&lam.l) {
            *u = d / l;
        }
        for ((u, d), l) in self.bu.c.iter_mut().zip(&d_s.c).zip(&lam.c) {
            *u = soc_div(l, d);
        }
    }
}

/// The interior-point state and workspace for k contacts.
struct Ipm {
    prob: Prob,
    sc: Scaling,
    kkt: Kkt,
    x: Vec<Vec3>,
    s: Rows,
    z: Rows,
    rx: Vec<Vec3>,
    rz: Rows,
    d_s: Rows,
    aff: Step,
    cmb: Step,
    /// The refinement's correction.
    corr: Step,
    work: Work,
}

impl Ipm {
    fn new(k: usize, nl: usize, soc: bool) -> Self {
        let (ln, nc) = (k * nl, if soc { k } else { 0 });
        Self {
            prob: Prob {
                k,
                nl,
                soc,
                arms: vec![Mat3::zeros(); k],
                lin: vec![Vec3::zeros(); ln],
                lin_b: vec![0.0; ln],
                cone: vec![Mat3::zeros(); nc],
                tangents: vec![(Vec3::zeros(), Vec3::zeros()); nc],
            },
            sc: Scaling {
                wl: vec![0.0; ln],
                wc: vec![Mat3::zeros(); nc],
                wci: vec![Mat3::zeros(); nc],
                lam: Rows::new(ln, nc),
            },
            kkt: Kkt::new(3 * k),
            x: vec![Vec3::zeros(); k],
            s: Rows::new(ln, nc),
            z: Rows::new(ln, nc),
            rx: vec![Vec3::zeros(); k],
            rz: Rows::new(ln, nc),
            d_s: Rows::new(ln, nc),
            aff: Step::new(k, ln, nc),
            cmb: Step::new(k, ln, nc),
            corr: Step::new(k, ln, nc),
            work: Work {
                bx: vec![Vec3::zeros(); k],
                bz: Rows::new(ln, nc),
                bu: Rows::new(ln, nc),
                u: Rows::new(ln, nc),
                v: Rows::new(ln, nc),
                t: Rows::new(ln, nc),
                tx: vec![Vec3::zeros(); k],
            },
        }
    }

    /// Writes the problem data for validated contacts (pyramids: with their bases).
    fn load(
        &mut self,
        cfg: &WrenchConfig,
        faces: &[FaceRow],
        bases: &[TangentBasis],
        contacts: &[Contact],
        com: &Point3,
    ) {
        let l = cfg.torque_length;
        let p = &mut self.prob;
        for (i, c) in contacts.iter().enumerate() {
            p.arms[i] = skew(&((c.point - com) / l));
            let n = c.normal;
            let base = i * p.nl;
            p.lin[base] = n;
            p.lin_b[base] = -1.0;
            if p.soc {
                let u = n / n.norm();
                let t1 = reference_axis(&u).cross(&u).normalize();
                let t2 = u.cross(&t1);
                p.tangents[i] = (t1, t2);
                p.cone[i] =
                    Mat3::from_rows(&[(n * cfg.mu).transpose(), -t1.transpose(), -t2.transpose()]);
            } else {
                for (r, f) in faces.iter().enumerate() {
                    p.lin[base + 1 + r] = f.row(&n, &bases[i], cfg.mu);
                    p.lin_b[base + 1 + r] = 0.0;
                }
            }
        }
        self.kkt.load_p(&p.arms);
    }

    /// r_x = Px + Aᵀz, r_z = Ax + s − b; returns (‖r_x‖∞, ‖r_z‖∞, ‖x‖∞, J).
    fn residuals(&mut self) -> (Real, Real, Real, Real) {
        let p = &self.prob;
        p.p_mul(&self.x, &mut self.rx);
        let j = 0.5
            * self
                .rx
                .iter()
                .zip(&self.x)
                .map(|(a, b)| a.dot(b))
                .sum::<Real>();
        p.at_mul(&self.z, &mut self.work.tx);
        for (r, a) in self.rx.iter_mut().zip(&self.work.tx) {
            *r += a;
        }
        p.a_mul(&self.x, &mut self.rz);
        self.rz.axpy(1.0, &self.s);
        for (r, b) in self.rz.l.iter_mut().zip(&p.lin_b) {
            *r -= b;
        }
        let rx = self.rx.iter().fold(0.0, |m: Real, v| m.max(v.amax()));
        let xn = self.x.iter().fold(0.0, |m: Real, v| m.max(v.amax()));
        (rx, self.rz.norm_inf(), xn, j)
    }

    /// The start of the module docs; false when the factorisation fails.
    fn start(&mut self) -> bool {
        let p = &self.prob;
        self.sc.identity();
        if !self.kkt.factor(p, &self.sc) {
            return false;
        }
        let w = &mut self.work;
        w.t.l.copy_from_slice(&p.lin_b);
        w.t.c.iter_mut().for_each(|c| *c = Vec3::zeros());
        p.at_mul(&w.t, &mut w.tx);
        for (r, a) in self.kkt.rhs.chunks_exact_mut(3).zip(&w.tx) {
            r.copy_from_slice(a.as_slice());
        }
        self.kkt.solve();
        for (x, v) in self.x.iter_mut().zip(self.kkt.sol.chunks_exact(3)) {
            *x = Vec3::new(v[0], v[1], v[2]);
        }
        p.a_mul(&self.x, &mut self.s);
        for (v, b) in self.s.l.iter_mut().zip(&p.lin_b) {
            *v = b - *v;
        }
        self.s.c.iter_mut().for_each(|v| *v = -*v);
        for (z, s) in self.z.l.iter_mut().zip(&self.s.l) {
            *z = -s;
        }
        for (z, s) in self.z.c.iter_mut().zip(&self.s.c) {
            *z = -s;
        }
        for r in [&mut self.s, &mut self.z] {
            let t = -r.min_eig();
            if t >= -1e-8 * r.norm_inf().max(1.0) {
                r.add_identity(1.0 + t);
            }
        }
        self.s.min_eig() > 0.0 && self.z.min_eig() > 0.0
    }

    /// The direction for the current residuals and `d_s` into `aff` or `cmb`, at the current
    /// scaling and factorisation: one solve of the module docs' elimination, then
    /// [`REFINE_STEPS`] steps of iterative refinement on the full Newton system.
    fn newton(&mut self, combined: bool) {
        let (p, sc, kkt, w) = (&self.prob, &self.sc, &mut self.kkt, &mut self.work);
        let step = if combined {
            &mut self.cmb
        } else {
            &mut self.aff
        };
        w.load_rhs(&self.rx, &self.rz, &self.d_s, &sc.lam);
        kkt_solve(p, sc, kkt, w, step);
        for _ in 0..REFINE_STEPS {
            // Residuals of the full system, in place of its right-hand sides.
            w.load_rhs(&self.rx, &self.rz, &self.d_s, &sc.lam);
            p.p_mul(&step.dx, &mut w.tx);
            for (b, v) in w.bx.iter_mut().zip(&w.tx) {
                *b -= v;
            }
            p.at_mul(&step.dz, &mut w.tx);
            for (b, v) in w.bx.iter_mut().zip(&w.tx) {
                *b -= v;
            }
            p.a_mul(&step.dx, &mut w.t);
            w.bz.axpy(-1.0, &w.t);
            w.bz.axpy(-1.0, &step.ds);
            sc.winv_mul(&step.ds, &mut step.tds);
            sc.w_mul(&step.dz, &mut step.tdz);
            w.bu.axpy(-1.0, &step.tds);
            w.bu.axpy(-1.0, &step.tdz);
            let err = w.bx.iter().fold(0.0, |m: Real, v| m.max(v.amax()));
            if err.max(w.bz.norm_inf()).max(w.bu.norm_inf()) <= REFINE_BELOW {
                break;
            }
            kkt_solve(p, sc, kkt, w, &mut self.corr);
            for (x, d) in step.dx.iter_mut().zip(&self.corr.dx) {
                *x += d;
            }
            step.ds.axpy(1.0, &self.corr.ds);
            step.dz.axpy(1.0, &self.corr.dz);
        }
        sc.winv_mul(&step.ds, &mut step.tds);
        sc.w_mul(&step.dz, &mut step.tdz);
    }

    /// The largest α with s + α ds and z + α dz in the cone (∞ when unbounded).
    fn max_step(&self, step: &Step) -> Real {
        let mut a = Real::INFINITY;
        for (x, d) in [(&self.s, &step.ds), (&self.z, &step.dz)] {
            for (x, d) in x.l.iter().zip(&d.l) {
                if *d < 0.0 {
                    a = a.min(-x / d);
                }
            }
            for (x, d) in x.c.iter().zip(&d.c) {
                a = a.min(soc_step(x, d));
            }
        }
        a
    }

    /// Runs the method of the module docs; returns the status and the iterations taken.
    fn run(&mut self, settings: &QpSettings) -> (SolverStatus, u32) {
        let tol = settings.tol;
        let nu = (self.s.l.len() + self.s.c.len()) as Real;
        let converged = |res: (Real, Real, Real, Real), gap: Real, tol: Real| {
            let (rx, rz, xn, j) = res;
            rx <= tol * (1.0 + xn) && rz <= tol * (1.0 + xn) && gap <= tol * j.max(1.0)
        };
        if !self.start() {
            return (SolverStatus::NumericalError, 0);
        }
        let mut failure = SolverStatus::MaxIterations;
        let mut it = 0;
        loop {
            let res = self.residuals();
            let gap = self.s.dot(&self.z);
            if !(res.0.is_finite() && res.1.is_finite() && gap.is_finite()) {
                return (SolverStatus::NumericalError, it);
            }
            if converged(res, gap, tol) {
                return (SolverStatus::Solved, it);
            }
            if it >= settings.max_iter {
                break;
            }
            if !self.sc.update(&self.s, &self.z) || !self.kkt.factor(&self.prob, &self.sc) {
                failure = SolverStatus::NumericalError;
                break;
            }
            let mu = gap / nu;
            // Affine direction: d_s = −λ∘λ.
            for (d, l) in self.d_s.l.iter_mut().zip(&self.sc.lam.l) {
                *d = -l * l;
            }
            for (d, l) in self.d_s.c.iter_mut().zip(&self.sc.lam.c) {
                *d = -soc_prod(l, l);
            }
            self.newton(false);
            let alpha_a = self.max_step(&self.aff).min(1.0);
            let sigma = (1.0 - alpha_a).powi(3);
            // Combined direction: d_s = −λ∘λ − (W⁻¹ds_a)∘(W dz_a) + σμe.
            let (tds, tdz) = (&self.aff.tds, &self.aff.tdz);
            for ((d, ts), tz) in self.d_s.l.iter_mut().zip(&tds.l).zip(&tdz.l) {
                *d += sigma * mu - ts * tz;
            }
            for ((d, ts), tz) in self.d_s.c.iter_mut().zip(&tds.c).zip(&tdz.c) {
                *d -= soc_prod(ts, tz);
                d.x += sigma * mu;
            }
            self.newton(true);
            let alpha = (0.99 * self.max_step(&self.cmb)).min(1.0);
            if alpha.is_nan() || alpha <= 1e-10 {
                failure = SolverStatus::InsufficientProgress;
                break;
            }
            for (x, d) in self.x.iter_mut().zip(&self.cmb.dx) {
                *x += d * alpha;
            }
            self.s.axpy(alpha, &self.cmb.ds);
            self.z.axpy(alpha, &self.cmb.dz);
            it += 1;
        }
        let res = self.residuals();
        let gap = self.s.dot(&self.z);
        if converged(res, gap, tol.sqrt()) {
            (SolverStatus::AlmostSolved, it)
        } else {
            (failure, it)
        }
    }
}

/// Solves P dx + Aᵀdz = b_x, A dx + ds = b_z, W⁻¹ds + W dz = b_u (`work.bx`, `bz`, `bu`) by
/// the elimination of the module docs: v = b_u − W⁻¹b_z, (P + AᵀW⁻²A) dx = b_x − AᵀW⁻¹v,
/// dz = W⁻¹(v + W⁻¹A dx), ds = b_z − A dx.
fn kkt_solve(p: &Prob, sc: &Scaling, kkt: &mut Kkt, w: &mut Work, step: &mut Step) {
    sc.winv_mul(&w.bz, &mut w.v);
    for (v, u) in w.v.l.iter_mut().zip(&w.bu.l) {
        *v = u - *v;
    }
    for (v, u) in w.v.c.iter_mut().zip(&w.bu.c) {
        *v = u - *v;
    }
    sc.winv_mul(&w.v, &mut w.t);
    p.at_mul(&w.t, &mut w.tx);
    for ((r, a), b) in kkt.rhs.chunks_exact_mut(3).zip(&w.tx).zip(&w.bx) {
        r.copy_from_slice((b - a).as_slice());
    }
    kkt.solve();
    for (x, v) in step.dx.iter_mut().zip(kkt.sol.chunks_exact(3)) {
        *x = Vec3::new(v[0], v[1], v[2]);
    }
    p.a_mul(&step.dx, &mut w.t);
    sc.winv_mul(&w.t, &mut w.u);
    w.u.axpy(1.0, &w.v);
    sc.winv_mul(&w.u, &mut step.dz);
    for ((ds, b), a) in step.ds.l.iter_mut().zip(&w.bz.l).zip(&w.t.l) {
        *ds = b - a;
    }
    for ((ds, b), a) in step.ds.c.iter_mut().zip(&w.bz.c).zip(&w.t.c) {
        *ds = b - a;
    }
}

/// The normal-equations matrix P + AᵀW⁻²A (row-major, 3k × 3k), its Cholesky factor, and the
/// right-hand side and solution of one solve.
struct Kkt {
    n: usize,
    p: Vec<Real>,
    h: Vec<Real>,
    u: Vec<Real>,
    rhs: Vec<Real>,
    sol: Vec<Real>,
}

impl Kkt {
    fn new(n: usize) -> Self {
        Self {
            n,
            p: vec![0.0; n * n],
            h: vec![0.0; n * n],
            u: vec![0.0; n * n],
            rhs: vec![0.0; n],
            sol: vec![0.0; n],
        }
    }

    /// P = 2GᵀG: block (a, b) is 2(I − S_a S_b).
    fn load_p(&mut self, arms: &[Mat3]) {
        let n = self.n;
        for (a, sa) in arms.iter().enumerate() {
            for (b, sb) in arms.iter().enumerate() {
                let blk = (Mat3::identity() - sa * sb) * 2.0;
                for r in 0..3 {
                    for c in 0..3 {
                        self.p[(3 * a + r) * n + 3 * b + c] = blk[(r, c)];
                    }
                }
            }
        }
    }

    /// Forms H = P + AᵀW⁻²A at the scaling `sc` and factors it; false on a non-finite pivot.
    fn factor(&mut self, p: &Prob, sc: &Scaling) -> bool {
        let n = self.n;
        self.h.copy_from_slice(&self.p);
        for i in 0..p.k {
            let mut d = Mat3::zeros();
            for r in 0..p.nl {
                let a = p.lin[i * p.nl + r] / sc.wl[i * p.nl + r];
                d += a * a.transpose();
            }
            if p.soc {
                let m = sc.wci[i] * p.cone[i];
                d += m.tr_mul(&m);
            }
            for r in 0..3 {
                for c in 0..3 {
                    self.h[(3 * i + r) * n + 3 * i + c] += d[(r, c)];
                }
            }
        }
        // Right-looking upper Cholesky H = UᵀU on the upper triangle of a copy.
        self.u.copy_from_slice(&self.h);
        let u = &mut self.u;
        for j in 0..n {
            let d = u[j * n + j];
            if !d.is_finite() {
                return false;
            }
            let d = d
                .max(Real::EPSILON * self.h[j * n + j])
                .max(Real::MIN_POSITIVE)
                .sqrt();
            u[j * n + j] = d;
            for v in &mut u[j * n + j + 1..(j + 1) * n] {
                *v /= d;
            }
            let (head, tail) = u.split_at_mut((j + 1) * n);
            let uj = &head[j * n..];
            for r in j + 1..n {
                let f = uj[r];
                let row = &mut tail[(r - j - 1) * n..(r - j) * n];
                for (a, b) in row[r..].iter_mut().zip(&uj[r..]) {
                    *a -= f * b;
                }
            }
        }
        true
    }

    /// sol = H⁻¹ rhs.
    fn solve(&mut self) {
        self.sol.copy_from_slice(&self.rhs);
        chol_solve(&self.u, self.n, &mut self.sol);
    }
}

/// Solves UᵀUy = b in place (U upper-triangular, row-major): the forward sweep in column
/// (axpy) form, the backward sweep as row dot products, both on contiguous rows of U.
fn chol_solve(u: &[Real], n: usize, b: &mut [Real]) {
    for j in 0..n {
        let row = &u[j * n..(j + 1) * n];
        let v = b[j] / row[j];
        b[j] = v;
        for (bi, uji) in b[j + 1..].iter_mut().zip(&row[j + 1..]) {
            *bi -= uji * v;
        }
    }
    for j in (0..n).rev() {
        let row = &u[j * n..(j + 1) * n];
        let dot: Real = row[j + 1..]
            .iter()
            .zip(&b[j + 1..])
            .map(|(a, x)| a * x)
            .sum();
        b[j] = (b[j] - dot) / row[j];
    }
}

/// det x = x₀² − ‖x₁‖² on SOC₃, as (x₀ − ‖x₁‖)(x₀ + ‖x₁‖).
fn soc_det(x: &Vec3) -> Real {
    let r = x.yz().norm();
    (x.x - r) * (x.x + r)
}

/// The Jordan product x ∘ y = (xᵀy, x₀y₁ + y₀x₁).
fn soc_prod(x: &Vec3, y: &Vec3) -> Vec3 {
    Vec3::new(x.dot(y), x.x * y.y + y.x * x.y, x.x * y.z + y.x * x.z)
}

/// u with x ∘ u = d: u₀ = (x₀d₀ − x₁·d₁)/det x, u₁ = (d₁ − u₀x₁)/x₀.
fn soc_div(x: &Vec3, d: &Vec3) -> Vec3 {
    let u0 = (x.x * d.x - x.y * d.y - x.z * d.z) / soc_det(x);
    Vec3::new(u0, (d.y - u0 * x.y) / x.x, (d.z - u0 * x.z) / x.x)
}

/// The NT scaling (W, W⁻¹) of the module docs at s, z ∈ int SOC₃; `None` otherwise.
fn soc_nt(s: &Vec3, z: &Vec3) -> Option<(Mat3, Mat3)> {
    let (ds, dz) = (soc_det(s), soc_det(z));
    if !(ds > 0.0 && dz > 0.0 && s.x > 0.0 && z.x > 0.0) {
        return None;
    }
    let (a, b) = (ds.sqrt(), dz.sqrt());
    let beta = (a / b).sqrt();
    let (sb, zb) = (s / a, z / b);
    let c = (2.0 * (1.0 + sb.dot(&zb))).sqrt();
    let w = Vec3::new(sb.x + zb.x, sb.y - zb.y, sb.z - zb.z) / c;
    let v = Vec3::new(w.x + 1.0, w.y, w.z) / (2.0 * (w.x + 1.0)).sqrt();
    let jd = Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0));
    let jv = Vec3::new(v.x, -v.y, -v.z);
    let wm = (v * v.transpose() * 2.0 - jd) * beta;
    let wi = (jv * jv.transpose() * 2.0 - jd) / beta;
    Some((wm, wi))
}

/// The largest α with x + αd ∈ SOC₃ for x in its interior (∞ when unbounded): the first
/// positive root of det(x + αd) = aα² + bα + c.
fn soc_step(x: &Vec3, d: &Vec3) -> Real {
    let a = d.x * d.x - d.y * d.y - d.z * d.z;
    let b = 2.0 * (x.x * d.x - x.y * d.y - x.z * d.z);
    let c = soc_det(x).max(0.0);
    let disc = b * b - 4.0 * a * c;
    if (a > 0.0 && b > 0.0) || disc < 0.0 {
        return Real::INFINITY;
    }
    if c == 0.0 {
        return if a >= 0.0 && b >= 0.0 {
            Real::INFINITY
        } else {
            0.0
        };
    }
    if a == 0.0 {
        return if b < 0.0 { -c / b } else { Real::INFINITY };
    }
    let t = if b >= 0.0 {
        -b - disc.sqrt()
    } else {
        -b + disc.sqrt()
    };
    let pos = |r: Real| if r > 0.0 { r } else { Real::INFINITY };
    pos(2.0 * c / t).min(pos(t / (2.0 * a)))
}
