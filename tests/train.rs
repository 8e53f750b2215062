//! The `train` binary end to end on a tiny MCAP dataset: it trains, writes the model folder and
//! the loss curves, prints `val_recon_cm: X` last, resumes, and fails clearly on bad input.
//! Run in release: `cargo test --release --test train`.

use dexgrasp::dataset::{CloudRecord, DatasetGrasp, DatasetWriter};
use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::json::GraspRecord;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandConfig, HandModel};
use dexgrasp::math::{Iso3, Point3, Vec3};
use dexgrasp::model::Proposer;
use std::path::Path;
use std::process::Command;

/// Grasp records of the soup can from `certify` at a few wrist poses.
fn grasp_records() -> Vec<GraspRecord> {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let scene = Scene::new(&model, &object, Iso3::translation(0.0, 0.0, 0.03285));
    let cfg = CertifyConfig::for_scene(&scene);
    [
        Iso3::new(Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.3, -2.0, 0.5)),
        Iso3::new(Vec3::new(0.1, 0.05, 0.2), Vec3::new(-1.0, 0.2, 0.1)),
        Iso3::new(Vec3::new(-0.05, 0.1, 0.15), Vec3::new(0.2, 0.9, -0.4)),
    ]
    .iter()
    .map(|w| {
        let q = HandConfig::neutral(&model, *w);
        let cert = certify(&scene, &q, &cfg).unwrap();
        GraspRecord::from_certificate(&scene, &q, &cert, 0.0)
    })
    .filter(|r| {
        r.contacts
            .iter()
            .all(|c| c.force.iter().all(|x| x.is_finite()))
    })
    .collect()
}

/// A cylinder cloud of the soup can's size standing on the table.
fn can_cloud(cloud_id: u32, n: usize) -> CloudRecord {
    let (points, normals) = (0..n)
        .map(|i| {
            let t = i as f64 * 2.399963;
            let z = 0.1 * (i as f64 + 0.5) / n as f64;
            (
                Point3::new(0.033 * t.cos(), 0.033 * t.sin(), z),
                Vec3::new(t.cos(), t.sin(), 0.0),
            )
        })
        .unzip();
    CloudRecord {
        cloud_id,
        object: "005_tomato_soup_can".into(),
        rest_pose: cloud_id as usize,
        points,
        normals,
        camera: None,
    }
}

fn write_dataset(path: &Path) {
    let records = grasp_records();
    assert!(records.len() >= 2);
    let mut w = DatasetWriter::new(path).unwrap();
    w.write_meta(&serde_json::json!({"schema": "dexgrasp.dataset/1", "seed": 0}))
        .unwrap();
    for c in 0..2 {
        w.write_cloud(&can_cloud(c, 400)).unwrap();
    }
    for i in 0..8 {
        let g = DatasetGrasp {
            cloud_id: (i % 2) as u32,
            view_clouds: vec![],
            object: "005_tomato_soup_can".into(),
            rest_pose: i % 2,
            assignment: [0, 1, 2],
            friction: 0.4,
            grasp: records[i % records.len()].clone(),
        };
        w.write_grasp(&g).unwrap();
    }
    w.finish().unwrap();
}

fn train(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_train"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn train_binary_trains_resumes_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds.mcap");
    write_dataset(&ds);
    let out = dir.path().join("model");
    let (ds_s, out_s) = (ds.to_str().unwrap(), out.to_str().unwrap());
    let common = [
        "--dataset",
        ds_s,
        "--out",
        out_s,
        "--batch",
        "2",
        "--points",
        "256",
        "--val-every",
        "2",
        "--checkpoint-every",
        "2",
    ];
    let (ok, stdout, stderr) = train(&[&common[..], &["--steps", "2"]].concat());
    assert!(ok, "train failed: {stderr}");
    let last = stdout.lines().last().unwrap();
    let v: f64 = last
        .strip_prefix("val_recon_cm: ")
        .expect(last)
        .parse()
        .unwrap();
    assert!(v.is_finite() && v > 0.0, "{last}");
    for f in [
        "weights.bpk",
        "config.json",
        "loss.csv",
        "loss.png",
        "checkpoint/state.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let p = Proposer::load(&out).unwrap();
    assert_eq!(p.config().num_points, 256);
    assert_eq!(p.model_file().steps, 2);

    let (ok, stdout, stderr) = train(&[&common[..], &["--steps", "3", "--resume"]].concat());
    assert!(ok, "resume failed: {stderr}");
    assert!(stdout.contains("resumed from step 2"), "{stdout}");
    assert_eq!(Proposer::load(&out).unwrap().model_file().steps, 3);
    let csv = std::fs::read_to_string(out.join("loss.csv")).unwrap();
    let steps: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(steps, ["2", "3"], "no lost or duplicated rows after resume");
}

#[test]
fn train_binary_bad_input_fails_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.mcap");
    let out = dir.path().join("m");
    let (ok, _, stderr) = train(&[
        "--dataset",
        missing.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "1",
    ]);
    assert!(!ok);
    assert!(stderr.contains("nope.mcap"), "{stderr}");

    let ds = dir.path().join("ds.mcap");
    write_dataset(&ds);
    let args = [
        "--dataset",
        ds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "1",
    ];
    let (ok, _, stderr) = train(&[&args[..], &["--holdout-object", "banana"]].concat());
    assert!(!ok);
    assert!(
        stderr.contains("banana") && stderr.contains("005_tomato_soup_can"),
        "{stderr}"
    );
    let (ok, _, stderr) = train(
        &[
            &args[..],
            &[
                "--variant",
                "shared-cloud",
                "--batch",
                "6",
                "--grasps-per-cloud",
                "4",
            ],
        ]
        .concat(),
    );
    assert!(!ok);
    assert!(
        stderr.contains("--grasps-per-cloud 4 must divide --batch 6"),
        "{stderr}"
    );
    if !cfg!(feature = "gpu") {
        let (ok, _, stderr) = train(&[&args[..], &["--device", "gpu"]].concat());
        assert!(!ok);
        assert!(stderr.contains("--features gpu"), "{stderr}");
    }
}
