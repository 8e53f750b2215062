//! Signed-distance queries on the real YCB mustard-bottle scan (16384 triangles), in the
//! optimiser's regime (within 2 cm of the surface) and uniformly in the bounding box grown by
//! 2 cm; plus surface sampling.
//!
//! Besides criterion's report, prints `sdf_queries_per_second: N (regime)` from a plain timing
//! loop over the same points, and the same for the cloud surface of a 1.5 mm Poisson-disk
//! cloud of the scan with estimated normals (`cloud_queries_per_second`, and the Jacobian
//! query `cloud_jacobian_queries_per_second` against `sdf_jacobian_queries_per_second`).
//! `patch_soup_can` times the 4 mm stable-normal patch query on the real soup-can scan.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dexgrasp::geometry::cloud::{CloudSurface, CloudSurfaceConfig};
use dexgrasp::geometry::cloud::{PointCloud, DEFAULT_NORMAL_NEIGHBOURS};
use dexgrasp::geometry::mesh_io::load_mesh;
use dexgrasp::geometry::patch::{patch_normal, PatchConfig};
use dexgrasp::geometry::sample::{sample_area_weighted, sample_poisson_count, sample_poisson_disk};
use dexgrasp::geometry::sdf::{ObjectSdf, SignSource};
use dexgrasp::geometry::Mesh;
use dexgrasp::math::{Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The real mustard-bottle scan in its own (scan) frame, from `$DEXGRASP_ASSETS` or
/// `../shared/assets`.
fn mustard() -> Mesh {
    ycb("006_mustard_bottle")
}

/// The real scan `NAME_textured.obj` in its own (scan) frame.
fn ycb(name: &str) -> Mesh {
    let assets = std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets"));
    let path = assets.join(format!("ycb/meshes/{name}_textured.obj"));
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

/// Jacobian queries per second over `points`, repeated for at least `budget`.
fn jacobian_queries_per_second(sdf: &ObjectSdf, points: &[Point3], budget: Duration) -> Real {
    let start = Instant::now();
    let mut done = 0usize;
    let mut acc = 0.0;
    while start.elapsed() < budget {
        for p in points {
            acc += sdf.query_with_jacobian(black_box(p)).dclosest[0];
        }
        done += points.len();
    }
    black_box(acc);
    done as Real / start.elapsed().as_secs_f64()
}

fn bench_cloud(c: &mut Criterion) {
    let mesh = mustard();
    let mesh_sdf = ObjectSdf::new(&mesh);
    let points: Vec<Point3> = sample_poisson_disk(&mesh, 0.0015, None, 5)
        .expect("scan has area")
        .iter()
        .map(|s| s.point)
        .collect();
    let t = Instant::now();
    let cloud = PointCloud::new("mustard cloud", points, None)
        .with_normals(DEFAULT_NORMAL_NEIGHBOURS)
        .expect("enough points");
    let normals_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let surface = CloudSurface::new(&cloud, CloudSurfaceConfig::default()).expect("valid cloud");
    println!(
        "cloud_build_ms: normals {normals_ms:.1}, surface {:.1} ({} points, support {:.2} mm)",
        t.elapsed().as_secs_f64() * 1e3,
        cloud.points.len(),
        1e3 * surface.support_radius()
    );
    let cloud_sdf = ObjectSdf::from_cloud(surface);
    let regimes = [
        ("near_surface_2cm", near_points(&mesh, 4096)),
        ("bbox_plus_2cm", box_points(&mesh, 4096)),
    ];
    for (name, pts) in &regimes {
        let budget = Duration::from_secs(2);
        let mesh_qps = queries_per_second(&mesh_sdf, pts, budget);
        let cloud_qps = queries_per_second(&cloud_sdf, pts, budget);
        let mesh_jqps = jacobian_queries_per_second(&mesh_sdf, pts, budget);
        let cloud_jqps = jacobian_queries_per_second(&cloud_sdf, pts, budget);
        let cs = cloud_sdf.cloud().expect("cloud backend");
        let iters: usize = pts
            .iter()
            .map(|p| cs.query_with_jacobian(p).iterations)
            .sum();
        println!("cloud_queries_per_second: {cloud_qps:.0} vs sdf {mesh_qps:.0} ({name})");
        println!(
            "cloud_jacobian_queries_per_second: {cloud_jqps:.0} vs sdf_jacobian_queries_per_second {mesh_jqps:.0} ({name})"
        );
        println!(
            "cloud_mean_iterations: {:.2} ({name})",
            iters as Real / pts.len() as Real
        );
    }
    let mut group = c.benchmark_group("cloud_mustard");
    for (name, pts) in &regimes {
        group.throughput(Throughput::Elements(pts.len() as u64));
        group.bench_function(*name, |b| {
            b.iter(|| {
                pts.iter()
                    .map(|p| cloud_sdf.query(black_box(p)).distance)
                    .sum::<Real>()
            })
        });
    }
    group.finish();
}

/// One stable-normal patch query (4 mm) at surface points of the real soup-can scan.
fn bench_patch(c: &mut Criterion) {
    let mesh = ycb("005_tomato_soup_can");
    let sdf = ObjectSdf::new(&mesh);
    let points: Vec<Point3> = sample_area_weighted(&mesh, 1024, 3)
        .expect("scan has area")
        .iter()
        .map(|s| s.point)
        .collect();
    let radius = PatchConfig::default().radius;
    let mut group = c.benchmark_group("patch_soup_can");
    group.throughput(Throughput::Elements(points.len() as u64));
    group.bench_function("patch_normal_4mm", |b| {
        b.iter(|| {
            points
                .iter()
                .filter_map(|p| patch_normal(&sdf, black_box(p), radius).ok())
                .map(|n| n.variation)
                .sum::<Real>()
        })
    });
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

criterion_group!(benches, bench_sdf, bench_cloud, bench_patch, bench_sampling);
criterion_main!(benches);
