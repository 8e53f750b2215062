//! Eq. (5) hot path: µs per J + ∇J with the reused solver, and the cold one-shot solve.
//!
//! `cargo bench --bench wrench` prints criterion's figures and, for quoting, plain lines
//! `wrench_j_grad_us: MODEL X` (reused solver), `wrench_cold_us: MODEL X` (setup included),
//! and `wrench_clarabel_solve_us: MODEL X` (clarabel's own `solve_time`, its floor); the dense
//! interior-point solver of [`dexgrasp::wrench::dense`] prints `wrench_j_grad_us: dense_MODEL X`
//! and its cold one-shot `wrench_cold_us: dense_MODEL X`. `wrench_j_grad_median_us: [dense_]MODEL X`
//! is the median over single calls (each timed alone) for both solvers. `wrench_margin_us:
//! circular X` is one [`dexgrasp::wrench::margin::disturbance_margin`] call (six directions,
//! μ = 0.3) and `wrench_squeeze_us: circular X` one
//! [`dexgrasp::wrench::margin::squeeze_forces`] call.
//! Contacts: 3 random points on an ellipsoid with semi-axes 5, 4 and 8 cm, L = 5 cm.

use criterion::{criterion_group, Criterion};
use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::wrench::dense::{solve_wrench_dense, DenseWrenchQp};
use dexgrasp::wrench::margin::{disturbance_margin, squeeze_forces};
use dexgrasp::wrench::qp::{solve_wrench, WrenchQp};
use dexgrasp::wrench::{Contact, FrictionModel, WrenchConfig, WrenchSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Instant;

fn contact_sets(n: usize) -> Vec<Vec<Contact>> {
    let ax = Vec3::new(0.05, 0.04, 0.08);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            (0..3)
                .map(|_| {
                    let z: Real = rng.random_range(-1.0..1.0);
                    let (th, ph) = (z.acos(), rng.random_range(0.0..std::f64::consts::TAU));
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
                .collect()
        })
        .collect()
}

/// Mean µs per call of `f(i)` over the sets, timed for at least `min_seconds`.
fn mean_us(n_sets: usize, min_seconds: f64, mut f: impl FnMut(usize)) -> f64 {
    let mut n = 0usize;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < min_seconds {
        for i in 0..n_sets {
            f(i);
        }
        n += n_sets;
    }
    start.elapsed().as_secs_f64() * 1e6 / n as f64
}

/// Median µs of single calls of `f(i)`, each timed alone, over `rounds` passes over the sets.
fn median_us(n_sets: usize, rounds: usize, mut f: impl FnMut(usize)) -> f64 {
    let mut t = Vec::with_capacity(n_sets * rounds);
    for _ in 0..rounds {
        for i in 0..n_sets {
            let t0 = Instant::now();
            f(i);
            t.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn bench(c: &mut Criterion) {
    let sets = contact_sets(256);
    let com = Point3::origin();
    let models = [
        ("circular", FrictionModel::Circular),
        ("inscribed8", FrictionModel::InscribedPyramid { faces: 8 }),
    ];
    let mut lines = Vec::new();
    for (name, model) in models {
        let config = WrenchConfig {
            friction: model,
            ..WrenchConfig::refinement(0.05)
        };
        let mut qp = WrenchQp::new(3, config).expect("valid config");
        let mut i = 0;
        c.bench_function(&format!("wrench_j_grad_reused_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % sets.len();
                black_box(qp.solve(black_box(&sets[i]), &com).expect("valid contacts"))
            })
        });
        c.bench_function(&format!("wrench_cold_one_shot_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % sets.len();
                black_box(solve_wrench(black_box(&sets[i]), &com, &config).expect("valid"))
            })
        });
        let (mut iters, mut clarabel_s, mut closures) = (0u64, 0.0, 0usize);
        for s in &sets {
            let sol = qp.solve(s, &com).expect("valid contacts");
            iters += u64::from(sol.iterations);
            clarabel_s += sol.solve_time_s;
            closures += usize::from(sol.is_closure());
        }
        let warm = mean_us(sets.len(), 1.0, |i| {
            black_box(qp.solve(&sets[i], &com).expect("valid contacts"));
        });
        let cold = mean_us(sets.len(), 1.0, |i| {
            black_box(solve_wrench(&sets[i], &com, &config).expect("valid"));
        });
        let median = median_us(sets.len(), 20, |i| {
            black_box(qp.solve(&sets[i], &com).expect("valid contacts"));
        });
        let mut dense = DenseWrenchQp::new(3, config).expect("valid config");
        c.bench_function(&format!("wrench_j_grad_reused_dense_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % sets.len();
                black_box(
                    dense
                        .solve(black_box(&sets[i]), &com)
                        .expect("valid contacts"),
                )
            })
        });
        let dense_warm = mean_us(sets.len(), 1.0, |i| {
            black_box(dense.solve(&sets[i], &com).expect("valid contacts"));
        });
        let dense_median = median_us(sets.len(), 20, |i| {
            black_box(dense.solve(&sets[i], &com).expect("valid contacts"));
        });
        let dense_cold = mean_us(sets.len(), 1.0, |i| {
            black_box(solve_wrench_dense(&sets[i], &com, &config).expect("valid"));
        });
        let (mut dense_iters, mut dense_closures) = (0u64, 0usize);
        for s in &sets {
            let sol = dense.solve(s, &com).expect("valid contacts");
            dense_iters += u64::from(sol.iterations);
            dense_closures += usize::from(sol.is_closure());
        }
        let n = sets.len() as f64;
        lines.push(format!("wrench_j_grad_us: {name} {warm:.1}"));
        lines.push(format!("wrench_j_grad_us: dense_{name} {dense_warm:.1}"));
        lines.push(format!("wrench_j_grad_median_us: {name} {median:.1}"));
        lines.push(format!(
            "wrench_j_grad_median_us: dense_{name} {dense_median:.1}"
        ));
        lines.push(format!("wrench_cold_us: dense_{name} {dense_cold:.1}"));
        lines.push(format!(
            "wrench_iterations: dense_{name} {:.1}   closures {dense_closures}/{}",
            dense_iters as f64 / n,
            sets.len()
        ));
        lines.push(format!("wrench_cold_us: {name} {cold:.1}"));
        lines.push(format!(
            "wrench_clarabel_solve_us: {name} {:.1}",
            clarabel_s * 1e6 / n
        ));
        lines.push(format!(
            "wrench_iterations: {name} {:.1}   closures {closures}/{}",
            iters as f64 / n,
            sets.len()
        ));
    }
    let mut i = 0;
    c.bench_function("wrench_disturbance_margin", |b| {
        b.iter(|| {
            i = (i + 1) % sets.len();
            black_box(disturbance_margin(black_box(&sets[i]), &com, 0.3).expect("valid"))
        })
    });
    c.bench_function("wrench_squeeze_forces", |b| {
        b.iter(|| {
            i = (i + 1) % sets.len();
            black_box(squeeze_forces(black_box(&sets[i]), &com, 0.3, 10.0))
        })
    });
    let margin = mean_us(sets.len(), 1.0, |i| {
        black_box(disturbance_margin(&sets[i], &com, 0.3).expect("valid"));
    });
    let squeeze = mean_us(sets.len(), 1.0, |i| {
        // Some random sets have no balanced forces (an error): timed all the same.
        black_box(squeeze_forces(&sets[i], &com, 0.3, 10.0).ok());
    });
    lines.push(format!("wrench_margin_us: circular {margin:.1}"));
    lines.push(format!("wrench_squeeze_us: circular {squeeze:.1}"));
    for l in lines {
        println!("{l}");
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
}
