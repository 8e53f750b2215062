//! `infer` with the shipped CVAE (data/model): proposals from the observed cloud are refined,
//! certified and written; a grasp planned on a point cloud alone also certifies against the
//! object's mesh.

mod common;

use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::geometry::sample::sample_poisson_count;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use std::io::Write;
use std::process::Command;

fn infer(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_infer"))
        .args(args)
        .env(
            dexgrasp::geometry::cache::CACHE_ENV,
            concat!(env!("CARGO_TARGET_TMPDIR"), "/derived-cache"),
        )
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Re-certifies every grasp of a file in `scene` from its record alone; returns how many pass.
fn recertified(scene: &Scene, path: &std::path::Path) -> (usize, usize) {
    let file = dexgrasp::grasp::json::read(path).unwrap();
    let names: Vec<&str> = scene.model.joints.iter().map(|j| j.name.as_str()).collect();
    let cfg = CertifyConfig::for_scene(scene);
    let pass = file
        .grasps
        .iter()
        .filter(|g| {
            let q = g.to_config(&names).unwrap();
            certify(scene, &q, &cfg).unwrap().certified
        })
        .count();
    (pass, file.grasps.len())
}

#[test]
fn shipped_model_plans_distinct_certified_grasps_on_the_builtin_can() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    let pics = dir.path().join("pictures");
    let (ok, stdout, err) = infer(&[
        "--object",
        "005_tomato_soup_can",
        "--grasps",
        "3",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--png",
        pics.to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}{err}");
    assert!(stdout.contains("z samples, "), "{stdout}");
    assert!(stdout.contains("H_mean"), "{stdout}");
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
    let scene = Scene::new(&model, &object, poses[0].body_to_world);
    let (pass, total) = recertified(&scene, &out);
    assert_eq!(total, 3, "{stdout}");
    assert_eq!(pass, 3, "every written grasp re-certifies from its record");
    assert_eq!(std::fs::read_dir(&pics).unwrap().count(), 3);
}

#[test]
fn a_point_cloud_alone_gives_grasps_that_certify_on_the_mesh() {
    // The built-in can standing upright, seen as 1500 points without normals and without
    // the face on the table.
    let model = HandModel::allegro_right();
    let (object, upright) = common::upright_soup_can();
    let dir = tempfile::tempdir().unwrap();
    let cloud = dir.path().join("can.xyz");
    let mut f = std::fs::File::create(&cloud).unwrap();
    for s in sample_poisson_count(&object.mesh, 1500, 7).unwrap() {
        let p = upright * s.point;
        if p.z > 0.003 {
            writeln!(f, "{} {} {}", p.x, p.y, p.z).unwrap();
        }
    }
    drop(f);
    let out = dir.path().join("grasps.json");
    let (ok, stdout, err) = infer(&[
        "--cloud",
        cloud.to_str().unwrap(),
        "--mass",
        "0.349",
        "--grasps",
        "2",
        "--seed",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stdout}{err}");
    let scene = Scene::new(&model, &object, upright);
    let (pass, total) = recertified(&scene, &out);
    assert!(total >= 1, "{stdout}");
    assert!(pass >= 1, "{pass} of {total} certify on the mesh\n{stdout}");
}
