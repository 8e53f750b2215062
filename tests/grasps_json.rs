//! The `dexgrasp.grasps/1` file: exact keys at every level, round trip, atomic write, errors
//! that name the file.

use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::json::{read, write_atomic, GraspRecord, GraspsFile, SCHEMA};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandConfig, HandModel};
use dexgrasp::math::{Iso3, Real, UnitQuat, Vec3};
use serde_json::Value;
use std::collections::BTreeSet;

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object().unwrap().keys().cloned().collect()
}

fn set(names: &[&str]) -> BTreeSet<String> {
    names.iter().map(|s| s.to_string()).collect()
}

fn norm(v: &Value) -> Real {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap().powi(2))
        .sum::<Real>()
        .sqrt()
}

/// A file with two grasps of the soup can lying on the table; the forces come from the fresh
/// QP inside `certify`.
fn with_file<R>(f: impl FnOnce(&HandModel, GraspsFile) -> R) -> R {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let pose = Iso3::from_parts(
        Vec3::new(0.01, -0.02, 0.03285).into(),
        UnitQuat::from_scaled_axis(Vec3::z() * 0.4),
    );
    let scene = Scene::new(&model, &object, pose);
    let cfg = CertifyConfig::for_scene(&scene);
    let grasps = [
        Iso3::new(Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.3, -2.0, 0.5)),
        Iso3::new(Vec3::new(0.1, 0.05, 0.2), Vec3::new(-1.0, 0.2, 0.1)),
    ]
    .iter()
    .map(|w| {
        let mut q = HandConfig::neutral(&model, *w);
        q.joints[model.joint_index("joint_13").unwrap()] = 0.7;
        let cert = certify(&scene, &q, &cfg).unwrap();
        GraspRecord::from_certificate(&scene, &q, &cert, 0.012)
    })
    .collect();
    f(&model, GraspsFile::new(&scene, cfg.wrench.mu, grasps))
}

#[test]
fn the_json_has_exactly_the_spec_keys() {
    with_file(|model, file| {
        let v = serde_json::to_value(&file).unwrap();
        assert_eq!(
            keys(&v),
            set(&["schema", "hand", "object", "friction", "grasps"])
        );
        assert_eq!(v["schema"], SCHEMA);
        assert_eq!(keys(&v["hand"]), set(&["name", "urdf", "root_link"]));
        assert_eq!(v["hand"]["root_link"], "hand_root");
        assert_eq!(v["hand"]["urdf"], "builtin:allegro_right");
        assert_eq!(
            keys(&v["object"]),
            set(&["name", "mesh", "mesh_to_object", "pose"])
        );
        assert_eq!(v["object"]["mesh"], "builtin:005_tomato_soup_can");
        assert_eq!((v["friction"].as_f64().unwrap() - 0.3).abs(), 0.0);
        let pose_keys = set(&["position", "quaternion"]);
        for p in [&v["object"]["mesh_to_object"], &v["object"]["pose"]] {
            assert_eq!(keys(p), pose_keys);
            assert!((norm(&p["quaternion"]) - 1.0).abs() < 1e-12);
        }
        for g in v["grasps"].as_array().unwrap() {
            // The spec's keys plus our one documented extension, `pregrasp_joints`, present
            // whenever the contact forces could be computed.
            assert_eq!(
                keys(g),
                set(&[
                    "wrist",
                    "joints",
                    "pregrasp_joints",
                    "contacts",
                    "metrics",
                    "certified",
                    "seconds"
                ])
            );
            let pre = g["pregrasp_joints"].as_object().unwrap();
            assert_eq!(pre.len(), model.joints.len());
            for j in &model.joints {
                assert!(pre[&j.name].is_f64(), "{}", j.name);
            }
            assert_eq!(keys(&g["wrist"]), pose_keys);
            let q = g["wrist"]["quaternion"].as_array().unwrap();
            assert_eq!(q.len(), 4);
            assert!((norm(&g["wrist"]["quaternion"]) - 1.0).abs() < 1e-12);
            assert!(q[0].as_f64().unwrap() >= 0.0);
            let names: Vec<&String> = g["joints"].as_object().unwrap().keys().collect();
            assert_eq!(names.len(), model.joints.len());
            for j in &model.joints {
                assert!(g["joints"][&j.name].is_f64(), "{}", j.name);
            }
            let contacts = g["contacts"].as_array().unwrap();
            let fingers: Vec<&str> = contacts
                .iter()
                .map(|c| c["finger"].as_str().unwrap())
                .collect();
            assert_eq!(fingers, ["thumb", "index", "middle"]);
            let links: Vec<&str> = contacts
                .iter()
                .map(|c| c["tip_link"].as_str().unwrap())
                .collect();
            assert_eq!(links, ["link_15_tip", "link_3_tip", "link_7_tip"]);
            for c in contacts {
                assert_eq!(
                    keys(c),
                    set(&[
                        "finger",
                        "tip_link",
                        "tip_center",
                        "point",
                        "normal",
                        "force"
                    ])
                );
                let arr = |k: &str| -> Vec<Real> {
                    c[k].as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap())
                        .collect()
                };
                assert!((norm(&c["normal"]) - 1.0).abs() < 1e-9);
                let (f, n) = (arr("force"), arr("normal"));
                let dot: Real = f.iter().zip(&n).map(|(a, b)| a * b).sum();
                assert!(dot < 0.0, "force · normal = {dot}");
            }
            // The spec's five metrics, plus only our documented extensions (README,
            // "grasps.json"), each present only when it could be computed.
            let spec = set(&[
                "wrench_residual",
                "force_ratio",
                "torque_ratio",
                "tip_signed_distances",
                "min_link_clearance",
            ]);
            let extensions = set(&[
                "min_self_clearance",
                "q1",
                "disturbance_margin",
                "normal_variation",
            ]);
            let got = keys(&g["metrics"]);
            assert!(spec.is_subset(&got), "{got:?}");
            assert!(
                got.difference(&spec).all(|k| extensions.contains(k)),
                "{got:?}"
            );
            assert_eq!(
                g["metrics"]["tip_signed_distances"]
                    .as_array()
                    .unwrap()
                    .len(),
                3
            );
            assert!(g["certified"].is_boolean());
            assert!(g["seconds"].is_f64());
        }
    });
}

#[test]
fn joints_are_written_in_urdf_order() {
    with_file(|model, file| {
        let text = serde_json::to_string(&file.grasps[0]).unwrap();
        let at: Vec<usize> = model
            .joints
            .iter()
            .map(|j| text.find(&format!("\"{}\":", j.name)).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
    });
}

#[test]
fn write_then_read_round_trips_and_leaves_no_temporary_file() {
    with_file(|model, file| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("grasps.json");
        write_atomic(&path, &file).unwrap();
        write_atomic(&path, &file).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back, file);
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["grasps.json"]);
        let joint_names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
        let q = back.grasps[1].to_config(&joint_names).unwrap();
        assert_eq!(q.joints[model.joint_index("joint_13").unwrap()], 0.7);
    });
}

#[test]
fn an_invalid_document_is_not_written_and_the_old_file_survives() {
    with_file(|_, mut file| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.json");
        write_atomic(&path, &file).unwrap();
        let before = std::fs::read(&path).unwrap();
        file.grasps[0].metrics.force_ratio = Real::NAN;
        let msg = write_atomic(&path, &file).unwrap_err().to_string();
        assert!(
            msg.contains("out.json") && msg.contains("force_ratio"),
            "{msg}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        let missing = dir.path().join("no/such/dir/g.json");
        let msg = write_atomic(&missing, &file).unwrap_err().to_string();
        assert!(msg.contains("g.json"), "{msg}");
    });
}

#[test]
fn reading_a_bad_file_names_it() {
    with_file(|_, file| {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("broken.json");
        std::fs::write(&bad, "{\"schema\": \"dexgrasp.grasps/1\", \"hand\": ").unwrap();
        let msg = read(&bad).unwrap_err().to_string();
        assert!(msg.contains("broken.json"), "{msg}");

        let mut v = serde_json::to_value(&file).unwrap();
        v["grasps"][0]["extra"] = Value::from(1);
        let extra = dir.path().join("extra.json");
        std::fs::write(&extra, v.to_string()).unwrap();
        let msg = read(&extra).unwrap_err().to_string();
        assert!(msg.contains("extra.json") && msg.contains("extra"), "{msg}");

        let mut v = serde_json::to_value(&file).unwrap();
        v["grasps"][0]["wrist"]["quaternion"] = serde_json::json!([1.0, 1.0, 0.0, 0.0]);
        let quat = dir.path().join("quat.json");
        std::fs::write(&quat, v.to_string()).unwrap();
        let msg = read(&quat).unwrap_err().to_string();
        assert!(msg.contains("quat.json") && msg.contains("norm"), "{msg}");

        let mut v = serde_json::to_value(&file).unwrap();
        v["schema"] = Value::from("dexgrasp.grasps/2");
        let schema = dir.path().join("schema.json");
        std::fs::write(&schema, v.to_string()).unwrap();
        let msg = read(&schema).unwrap_err().to_string();
        assert!(
            msg.contains("schema.json") && msg.contains("grasps/2"),
            "{msg}"
        );

        let msg = read(&dir.path().join("absent.json"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("absent.json"), "{msg}");
    });
}
