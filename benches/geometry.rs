//! Signed-distance queries on the real YCB mustard-bottle scan (16384 triangles), in the
//! optimiser's regime (within 2 cm of the surface) and uniformly in the bounding box grown by
//! 2 cm; plus surface sampling.
//!
//! Besides criterion's report, prints `sdf_queries_per_second: N (regime)` from a plain timing
//! loop over the same points.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dexgrasp::geometry::mesh_io::load_mesh;
use dexgrasp::geometry::sample::{sample_area_weighted, sample_poisson_count};
use dexgrasp::geometry::sdf::{ObjectSdf, SignSource};
use dexgrasp::geometry::Mesh;
use dexgrasp::math::{Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The real mustard-bottle scan in its own (scan) frame.
fn mustard() -> Mesh {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/assets/ycb/meshes/006_mustard_bottle_textured.obj");
    load_mesh(&path, 1.0).unwrap_or_else(|e| panic!("{e}"))
}

/// Surface samples moved along their normal by U(−2 cm, 2 cm).
fn near_points(mesh: &Mesh, n: usize) -> Vec<Point3> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    sample_area_weighted(mesh, n, 2)
        .expect("scan has area")
        .iter()
        .map(|s| s.point + s.normal * rng.random_range(-0.02..0.02))
        .collect()
}

/// Uniform in the bounding box grown by 2 cm.
fn box_points(mesh: &Mesh, n: usize) -> Vec<Point3> {
    let (lo, hi) = mesh.aabb().expect("scan has vertices");
    let pad = Vec3::repeat(0.02);
    let (lo, hi) = (lo - pad, hi + pad);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    (0..n)
        .map(|_| Point3::from(Vec3::from_fn(|i, _| rng.random_range(lo[i]..hi[i]))))
        .collect()
}

/// Queries per second over `points`, repeated for at least `budget`.
fn queries_per_second(sdf: &ObjectSdf, points: &[Point3], budget: Duration) -> Real {
    let start = Instant::now();
    let mut done = 0usize;
    let mut acc = 0.0;
    while start.elapsed() < budget {
        for p in points {
            acc += sdf.signed_distance(black_box(p));
        }
        done += points.len();
    }
    black_box(acc);
    done as Real / start.elapsed().as_secs_f64()
}

fn bench_sdf(c: &mut Criterion) {
    let mesh = mustard();
    let t = Instant::now();
    let sdf = ObjectSdf::new(&mesh);
    println!(
        "sdf_build_ms: {:.1} ({} triangles, {:?})",
        t.elapsed().as_secs_f64() * 1e3,
        mesh.faces.len(),
        sdf.defects()
    );
    let regimes = [
        ("near_surface_2cm", near_points(&mesh, 4096)),
        ("bbox_plus_2cm", box_points(&mesh, 4096)),
    ];
    for (name, points) in &regimes {
        let qps = queries_per_second(&sdf, points, Duration::from_secs(2));
        let fallback = points
            .iter()
            .filter(|p| sdf.query_traced(p).1 == SignSource::WindingNumber)
            .count();
        println!("sdf_queries_per_second: {qps:.0} ({name})");
        println!("sdf_winding_fallback: {fallback}/{} ({name})", points.len());
    }
    let mut group = c.benchmark_group("sdf_mustard");
    for (name, points) in &regimes {
        group.throughput(Throughput::Elements(points.len() as u64));
        group.bench_function(*name, |b| {
            b.iter(|| {
                points
                    .iter()
                    .map(|p| sdf.query(black_box(p)).distance)
                    .sum::<Real>()
            })
        });
    }
    group.finish();
}

fn bench_sampling(c: &mut Criterion) {
    let mesh = mustard();
    let mut group = c.benchmark_group("sample_mustard");
    group.sample_size(10);
    group.bench_function("area_weighted_4096", |b| {
        b.iter(|| sample_area_weighted(&mesh, 4096, black_box(7)).map(|s| s.len()))
    });
    group.bench_function("poisson_count_1024", |b| {
        b.iter(|| sample_poisson_count(&mesh, 1024, black_box(7)).map(|s| s.len()))
    });
    group.finish();
}

criterion_group!(benches, bench_sdf, bench_sampling);
criterion_main!(benches);
