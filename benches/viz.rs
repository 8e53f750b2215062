//! The pictures and the scene file: rendering one grasp (two 640 × 480 views, 2 × 2
//! supersampling) and writing an MCAP scene, on the built-in soup can and the real mustard scan.
//!
//! `cargo bench --bench viz` prints plain lines `render_ms_<object>: T` (median of 9) and
//! `mcap_ms_<object>_10_frames: T`, `mcap_kib_<object>_10_frames: S`.

use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::mesh::Mesh;
use dexgrasp::hand::{HandConfig, HandModel};
use dexgrasp::math::{Iso3, Real, UnitQuat, Vec3};
use dexgrasp::viz::render::{render_views, RenderOptions};
use dexgrasp::viz::scene::{posed_hand, ContactPart};
use dexgrasp::viz::{foxglove, GraspFrame};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

/// `$DEXGRASP_ASSETS/ycb/meshes`, else `../shared/assets/ycb/meshes` beside the repository.
fn ycb_dir() -> PathBuf {
    std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets"))
        .join("ycb/meshes")
}

/// A grasp-like frame: the object standing (body y → world z) on the table, the palm beside
/// it, three contacts around it pushing inwards with 1–3 N.
fn frame<'a>(model: &HandModel, mesh: &'a Mesh) -> GraspFrame<'a> {
    let (lo, hi) = mesh.aabb().expect("a mesh");
    let body_to_world = Iso3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, hi.y),
        UnitQuat::from_axis_angle(&Vec3::x_axis(), std::f64::consts::FRAC_PI_2),
    );
    let radius = 0.5 * (hi.x - lo.x);
    let wrist = Iso3::new(Vec3::new(-radius - 0.05, 0.0, 0.08), Vec3::zeros());
    let mut q = HandConfig::neutral(model, wrist);
    for (j, v) in q.joints.iter_mut().enumerate() {
        *v += 0.15 * (j % 4) as Real;
    }
    q.clamp_to_limits(model);
    let contacts = ["thumb", "index", "middle"]
        .iter()
        .enumerate()
        .map(|(k, finger)| {
            let a = 2.0 * std::f64::consts::PI * k as Real / 3.0;
            let normal = Vec3::new(a.cos(), a.sin(), 0.0);
            let point = nalgebra::Point3::new(0.0, 0.0, 0.06) + radius * normal;
            ContactPart {
                finger: finger.to_string(),
                tip_center: point + 0.01 * normal,
                point,
                normal,
                force: -(1.0 + k as Real) * normal,
            }
        })
        .collect();
    GraspFrame::new(
        "bench".into(),
        mesh,
        body_to_world,
        posed_hand(model, &q).expect("a valid configuration"),
        contacts,
        None,
        vec![],
    )
    .expect("a valid frame")
}

fn main() {
    let model = HandModel::allegro_right();
    let mut meshes = vec![(
        "builtin_soup_can",
        catalogue::find("005_tomato_soup_can")
            .unwrap()
            .builtin_mesh(),
    )];
    match catalogue::find("006_mustard_bottle")
        .unwrap()
        .load_scan(&ycb_dir())
    {
        Ok(mesh) => meshes.push(("mustard_scan", mesh)),
        Err(e) => println!("skipping the real scan: {e}"),
    }
    let options = RenderOptions::default();
    let dir = tempfile::tempdir().expect("a temp dir");
    for (name, mesh) in &meshes {
        let frame = frame(&model, mesh);
        let mut times: Vec<f64> = (0..9)
            .map(|_| {
                let t = Instant::now();
                black_box(render_views(&frame, &options).expect("render"));
                1e3 * t.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        println!(
            "render_ms_{name}: {:.1}  ({} triangles, {} × {} two views, supersample {})",
            times[4],
            mesh.faces.len(),
            2 * options.width,
            options.height,
            options.supersample
        );
        let frames: Vec<GraspFrame> = (0..10).map(|_| frame.clone()).collect();
        let path = dir.path().join(format!("{name}.mcap"));
        let t = Instant::now();
        let summary = foxglove::write_scene(&path, &frames).expect("write");
        println!(
            "mcap_ms_{name}_10_frames: {:.1}",
            1e3 * t.elapsed().as_secs_f64()
        );
        println!(
            "mcap_kib_{name}_10_frames: {:.0}",
            summary.bytes as f64 / 1024.0
        );
    }
}
