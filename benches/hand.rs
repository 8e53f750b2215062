//! Hand hot paths: FK + tip Jacobians, and full-hand clearance against the real mustard scan.
//!
//! `cargo bench --bench hand` prints criterion's figures and, for quoting, plain lines
//! `fk_jacobian_per_second: N` and `clearance_evals_per_second: N` from a timed loop.

use criterion::{criterion_group, Criterion};
use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::sample::sample_poisson_disk;
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::hand::collision::{ClearanceConfig, HandCollider, ObjectCollider};
use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real, UnitQuat, Vec3};
use nalgebra::Matrix3xX;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

fn ycb_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets/ycb/meshes")
}

/// A grasp-like scene: the mustard bottle standing at the origin, the palm about 1 cm from its side.
struct Scene {
    model: HandModel,
    config: HandConfig,
    sdf: ObjectSdf,
    samples: Vec<Point3>,
    body_to_world: Iso3,
}

fn scene() -> Scene {
    let entry = catalogue::find("006_mustard_bottle").expect("catalogue entry");
    let mesh = entry
        .load_scan(&ycb_dir())
        .expect("real mustard scan in ../shared/assets");
    let sdf = ObjectSdf::new(&mesh);
    let mut samples: Vec<Point3> = mesh.vertices.clone();
    samples.extend(
        sample_poisson_disk(&mesh, 0.0015, None, 7)
            .expect("sampling")
            .iter()
            .map(|s| s.point),
    );
    // Body y is the bottle's axis: stand it up (y → z).
    let body_to_world = Iso3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.1),
        UnitQuat::from_axis_angle(&Vec3::x_axis(), -std::f64::consts::FRAC_PI_2),
    );
    let model = HandModel::allegro_right();
    // Palm normal (+x of hand_root) towards the bottle, fingers up.
    let wrist = Iso3::new(Vec3::new(-0.068, 0.0, 0.02), Vec3::zeros());
    let mut config = HandConfig::neutral(&model, wrist);
    for (j, v) in config.joints.iter_mut().enumerate() {
        *v += 0.3 * ((j % 4) as Real) * 0.5;
    }
    config.clamp_to_limits(&model);
    Scene {
        model,
        config,
        sdf,
        samples,
        body_to_world,
    }
}

fn rate(mut f: impl FnMut(), min_seconds: f64) -> f64 {
    let mut n = 0u64;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < min_seconds {
        for _ in 0..64 {
            f();
        }
        n += 64;
    }
    n as f64 / start.elapsed().as_secs_f64()
}

fn bench(c: &mut Criterion) {
    let s = scene();
    let model = &s.model;
    let mut kin = Kinematics::new(model, &s.config);
    let mut jac = Matrix3xX::zeros(model.dof());

    let mut fk_jac = |kin: &mut Kinematics, q: &HandConfig| {
        kin.update(model, q);
        for &t in &model.planner_fingers {
            let x = kin.fingertip_center(model, t);
            kin.point_jacobian_into(model, model.fingertips[t].link, &x, &mut jac);
            black_box(&jac);
        }
    };
    c.bench_function("fk_plus_3_tip_jacobians", |b| {
        b.iter(|| fk_jac(&mut kin, black_box(&s.config)))
    });

    let collider = HandCollider::new(model, ClearanceConfig::default());
    let object = ObjectCollider::new(&s.sdf, s.body_to_world, &s.samples);
    let kin0 = Kinematics::new(model, &s.config);
    let near = collider.evaluate(model, &kin0, Some(&object), true);
    let min = near
        .iter()
        .map(|c| c.distance)
        .fold(Real::INFINITY, Real::min);
    println!(
        "scene: {} shapes, {} clearances, min clearance {:.4} m",
        collider.shapes.len(),
        near.len(),
        min
    );
    c.bench_function("full_hand_clearance_object_and_table", |b| {
        b.iter(|| black_box(collider.evaluate(model, &kin0, Some(&object), true)))
    });

    let fk_rate = rate(|| fk_jac(&mut kin, &s.config), 1.0);
    println!("fk_jacobian_per_second: {fk_rate:.0}   (FK of all links + 3 fingertip Jacobians)");
    let cl_rate = rate(
        || {
            drop(black_box(collider.evaluate(
                model,
                &kin0,
                Some(&object),
                true,
            )))
        },
        2.0,
    );
    println!("clearance_evals_per_second: {cl_rate:.0}   (every hand shape vs object and table, with gradients)");
}

criterion_group!(benches, bench);

fn main() {
    benches();
    criterion::Criterion::default()
        .configure_from_args()
        .final_summary();
}
