//! The Newton system of the dense solver: its elimination to the 3k × 3k normal equations
//! (P + AᵀW⁻²A) dx = …, their Cholesky factorisation with floored pivots, and the solves.

use super::ipm::{Prob, Scaling, Step, Work};
use crate::math::{Mat3, Real, Vec3};

/// Solves P dx + Aᵀdz = b_x, A dx + ds = b_z, W⁻¹ds + W dz = b_u (`work.bx`, `bz`, `bu`) by
/// the elimination of the module docs: v = b_u − W⁻¹b_z, (P + AᵀW⁻²A) dx = b_x − AᵀW⁻¹v,
/// dz = W⁻¹(v + W⁻¹A dx), ds = b_z − A dx.
pub(super) fn kkt_solve(p: &Prob, sc: &Scaling, kkt: &mut Kkt, w: &mut Work, step: &mut Step) {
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
pub(super) struct Kkt {
    n: usize,
    p: Vec<Real>,
    h: Vec<Real>,
    u: Vec<Real>,
    pub(super) rhs: Vec<Real>,
    pub(super) sol: Vec<Real>,
}

impl Kkt {
    pub(super) fn new(n: usize) -> Self {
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
    pub(super) fn load_p(&mut self, arms: &[Mat3]) {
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
    pub(super) fn factor(&mut self, p: &Prob, sc: &Scaling) -> bool {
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
    pub(super) fn solve(&mut self) {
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
