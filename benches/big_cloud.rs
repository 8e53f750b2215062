//! A 10⁶-point cloud through the `infer --cloud` path: a ball of radius 4 cm on the table
//! (the whole sphere, evenly spread by a Fibonacci lattice), written to a temporary `.xyz`,
//! loaded with `load_cloud` and `Object::from_cloud` as `cli::ObjectArgs` does, then planned
//! with the shipped model until the first certified grasp.
//!
//! `cargo bench --bench big_cloud` prints the stage times and `big_cloud_first_grasp_s`
//! (load to first grasp, file writing excluded) and `big_cloud_peak_rss_mb` (`VmHWM`); the
//! target is ≤ 5 s and ≤ 300 MB.

use dexgrasp::geometry::cloud::load_cloud;
use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Iso3, Real};
use dexgrasp::model::Proposer;
use dexgrasp::pipeline::plan_grasps::{observed_cloud, plan, CvaeProposer, PlanConfig};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

const POINTS: usize = 1_000_000;
const RADIUS: Real = 0.04;

/// Peak resident set size of this process, MB (`VmHWM` of `/proc/self/status`).
fn peak_rss_mb() -> Option<Real> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: Real = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn main() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("ball.xyz");
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).expect("ball.xyz"));
        let golden = std::f64::consts::PI * (3.0 - Real::sqrt(5.0));
        for i in 0..POINTS {
            let z = 1.0 - 2.0 * (i as Real + 0.5) / POINTS as Real;
            let r = (1.0 - z * z).sqrt();
            let t = golden * i as Real;
            writeln!(
                f,
                "{:.6} {:.6} {:.6}",
                RADIUS * r * t.cos(),
                RADIUS * r * t.sin(),
                RADIUS * (1.0 + z)
            )
            .expect("writing ball.xyz");
        }
    }
    let model = Proposer::load(&PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/model"
    )))
    .expect("the shipped model in data/model");
    let hand = HandModel::allegro_right();

    let t0 = Instant::now();
    let cloud = load_cloud(&path, 1.0).expect("the ball loads");
    let t_load = t0.elapsed().as_secs_f64();
    let object = Object::from_cloud("ball", cloud, None, Default::default()).expect("an object");
    let t_object = t0.elapsed().as_secs_f64();
    let scene = Scene::new(&hand, &object, Iso3::identity());
    let (points, normals) =
        observed_cloud(&scene, model.config().observed_points, 0).expect("an observed cloud");
    let t_scene = t0.elapsed().as_secs_f64();
    let mut proposer = CvaeProposer {
        model: &model,
        points,
        normals,
    };
    let config = PlanConfig {
        grasps: 1,
        budget_seconds: 60.0,
        ..PlanConfig::default()
    };
    let report = plan(&scene, &mut proposer, &config, |_, _| {}).expect("planning runs");
    let total = t0.elapsed().as_secs_f64();
    println!(
        "big_cloud stages: load {t_load:.2} s, object (normals, surface, hull, closed mesh) {:.2} s, scene and observed cloud {:.2} s, planning {:.2} s; {} surface points, a closed mesh of {} triangles; {} grasps after {} z samples",
        t_object - t_load,
        t_scene - t_object,
        total - t_scene,
        object.cloud_surface().map_or(0, |s| s.points().len()),
        object.mesh.faces.len(),
        report.grasps.len(),
        report.z_samples
    );
    println!("big_cloud_first_grasp_s: {total:.2}");
    println!(
        "big_cloud_peak_rss_mb: {:.0}",
        peak_rss_mb().unwrap_or(Real::NAN)
    );
    assert!(!report.grasps.is_empty(), "no grasp on the ball");
    assert!(
        !object.mesh.faces.is_empty(),
        "the ball's cloud gave no closed mesh"
    );
}
