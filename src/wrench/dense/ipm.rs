//! The interior-point iteration of the dense solver: the row vectors, the problem data in
//! normalised units, the Nesterov–Todd scaling and the Mehrotra predictor–corrector loop of
//! [`super`]'s module docs.

use clarabel::solver::SolverStatus;

use super::kkt::{kkt_solve, Kkt};
use super::soc::{soc_div, soc_nt, soc_prod, soc_step};
use crate::math::{skew, Mat3, Point3, Real, Vec3};
use crate::wrench::cone::{reference_axis, FaceRow, TangentBasis};
use crate::wrench::qp::QpSettings;
use crate::wrench::{Contact, WrenchConfig};

/// A vector over the rows: the linear rows (contact-major) and one SOC₃ per contact.
pub(super) struct Rows {
    pub(super) l: Vec<Real>,
    pub(super) c: Vec<Vec3>,
}

impl Rows {
    pub(super) fn new(nl: usize, nc: usize) -> Self {
        Self {
            l: vec![0.0; nl],
            c: vec![Vec3::zeros(); nc],
        }
    }

    pub(super) fn dot(&self, o: &Rows) -> Real {
        let l: Real = self.l.iter().zip(&o.l).map(|(a, b)| a * b).sum();
        l + self.c.iter().zip(&o.c).map(|(a, b)| a.dot(b)).sum::<Real>()
    }

    pub(super) fn norm_inf(&self) -> Real {
        let l = self.l.iter().fold(0.0, |m: Real, v| m.max(v.abs()));
        self.c.iter().fold(l, |m, v| m.max(v.amax()))
    }

    /// self += a·o.
    pub(super) fn axpy(&mut self, a: Real, o: &Rows) {
        for (s, v) in self.l.iter_mut().zip(&o.l) {
            *s += a * v;
        }
        for (s, v) in self.c.iter_mut().zip(&o.c) {
            *s += v * a;
        }
    }

    /// The smallest cone eigenvalue: minᵢ sᵢ on R₊, s₀ − ‖s₁‖ on a SOC.
    pub(super) fn min_eig(&self) -> Real {
        let l = self.l.iter().fold(Real::INFINITY, |m, &v| m.min(v));
        self.c.iter().fold(l, |m, v| m.min(v.x - v.yz().norm()))
    }

    /// self += a·e.
    pub(super) fn add_identity(&mut self, a: Real) {
        self.l.iter_mut().for_each(|v| *v += a);
        self.c.iter_mut().for_each(|v| v.x += a);
    }
}

/// One Newton direction with its scaled parts W⁻¹ds and W dz.
pub(super) struct Step {
    pub(super) dx: Vec<Vec3>,
    pub(super) ds: Rows,
    pub(super) dz: Rows,
    pub(super) tds: Rows,
    pub(super) tdz: Rows,
}

impl Step {
    pub(super) fn new(k: usize, nl: usize, nc: usize) -> Self {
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
pub(super) struct Prob {
    pub(super) k: usize,
    /// Linear rows per contact.
    pub(super) nl: usize,
    /// Whether each contact has a SOC₃ (the circular model).
    pub(super) soc: bool,
    /// Sᵢ = [(pᵢ − c)/L]×.
    pub(super) arms: Vec<Mat3>,
    /// Linear row vectors aᵣ (aᵣ·xᵢ + s = bᵣ), contact-major.
    pub(super) lin: Vec<Vec3>,
    pub(super) lin_b: Vec<Real>,
    /// The SOC₃ rows [μ n̂ᵀ; −t̂₁ᵀ; −t̂₂ᵀ] (b = 0).
    pub(super) cone: Vec<Mat3>,
    /// (t̂₁, t̂₂) per contact, to map the SOC₃ duals back.
    pub(super) tangents: Vec<(Vec3, Vec3)>,
}

impl Prob {
    /// out = A x.
    pub(super) fn a_mul(&self, x: &[Vec3], out: &mut Rows) {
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
    pub(super) fn at_mul(&self, y: &Rows, out: &mut [Vec3]) {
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
    pub(super) fn p_mul(&self, x: &[Vec3], out: &mut [Vec3]) {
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
pub(super) struct Scaling {
    pub(super) wl: Vec<Real>,
    pub(super) wc: Vec<Mat3>,
    pub(super) wci: Vec<Mat3>,
    pub(super) lam: Rows,
}

impl Scaling {
    /// out = W⁻¹ y.
    pub(super) fn winv_mul(&self, y: &Rows, out: &mut Rows) {
        for ((o, y), w) in out.l.iter_mut().zip(&y.l).zip(&self.wl) {
            *o = y / w;
        }
        for ((o, y), w) in out.c.iter_mut().zip(&y.c).zip(&self.wci) {
            *o = w * y;
        }
    }

    /// out = W y.
    pub(super) fn w_mul(&self, y: &Rows, out: &mut Rows) {
        for ((o, y), w) in out.l.iter_mut().zip(&y.l).zip(&self.wl) {
            *o = y * w;
        }
        for ((o, y), w) in out.c.iter_mut().zip(&y.c).zip(&self.wc) {
            *o = w * y;
        }
    }

    /// W = I.
    pub(super) fn identity(&mut self) {
        self.wl.iter_mut().for_each(|w| *w = 1.0);
        self.wc.iter_mut().for_each(|w| *w = Mat3::identity());
        self.wci.iter_mut().for_each(|w| *w = Mat3::identity());
    }

    /// NT scaling at (s, z); false when either has left the cone's interior.
    pub(super) fn update(&mut self, s: &Rows, z: &Rows) -> bool {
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
pub(super) struct Work {
    pub(super) bx: Vec<Vec3>,
    pub(super) bz: Rows,
    pub(super) bu: Rows,
    pub(super) u: Rows,
    pub(super) v: Rows,
    pub(super) t: Rows,
    pub(super) tx: Vec<Vec3>,
}

impl Work {
    /// b_x = −r_x, b_z = −r_z, b_u = λ⧵d_s.
    pub(super) fn load_rhs(&mut self, rx: &[Vec3], rz: &Rows, d_s: &Rows, lam: &Rows) {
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
pub(super) struct Ipm {
    pub(super) prob: Prob,
    sc: Scaling,
    kkt: Kkt,
    pub(super) x: Vec<Vec3>,
    s: Rows,
    pub(super) z: Rows,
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
    pub(super) fn new(k: usize, nl: usize, soc: bool) -> Self {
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
    pub(super) fn load(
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
    pub(super) fn run(&mut self, settings: &QpSettings) -> (SolverStatus, u32) {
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
