//! The dataset MCAP file: exact round trip, self-describing channels read with the mcap crate
//! alone, chunked zstd, atomic writes, and errors that name the file and the record.

use dexgrasp::dataset::records::{CLOUD_SCHEMA_NAME, GRASP_SCHEMA_NAME, META_SCHEMA_NAME};
use dexgrasp::dataset::{read_dataset, CloudRecord, Dataset, DatasetGrasp, DatasetWriter};
use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::json::GraspRecord;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandConfig, HandModel};
use dexgrasp::math::{Iso3, Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::Path;

/// A cloud of `n` random points with random unit normals (values with full 53-bit mantissas,
/// so an inexact float path would show).
fn cloud(cloud_id: u32, object: &str, rest_pose: usize, n: usize, seed: u64) -> CloudRecord {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut v = || rng.random_range(-0.1..0.1);
    let points = (0..n).map(|_| Point3::new(v(), v(), v().abs())).collect();
    let normals = (0..n)
        .map(|_| Vec3::new(v(), v(), v() + 0.3).normalize())
        .collect();
    CloudRecord {
        cloud_id,
        object: object.into(),
        rest_pose,
        points,
        normals,
        camera: None,
    }
}

/// Grasp records of the soup can from `certify` at a few wrist poses (real joint names,
/// forces and metrics; certified or not does not matter to the format).
fn grasp_records() -> Vec<GraspRecord> {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let pose = Iso3::translation(0.0, 0.0, 0.03285);
    let scene = Scene::new(&model, &object, pose);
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

fn tiny_dataset() -> Dataset {
    let clouds = vec![
        cloud(0, "005_tomato_soup_can", 0, 300, 1),
        cloud(1, "005_tomato_soup_can", 1, 257, 2),
    ];
    let records = grasp_records();
    assert!(records.len() >= 2, "need grasp records with finite forces");
    let grasps = records
        .into_iter()
        .enumerate()
        .map(|(i, grasp)| DatasetGrasp {
            cloud_id: (i % 2) as u32,
            view_clouds: vec![],
            object: "005_tomato_soup_can".into(),
            rest_pose: i % 2,
            assignment: [i, 17 + i, 101 - i],
            friction: 0.3,
            grasp,
        })
        .collect();
    let meta = serde_json::json!({"schema": "dexgrasp.dataset/1", "seed": 7, "note": "test"});
    Dataset {
        meta,
        clouds,
        grasps,
    }
}

fn write(path: &Path, d: &Dataset) {
    let mut w = DatasetWriter::new(path).unwrap();
    w.write_meta(&d.meta).unwrap();
    for c in &d.clouds {
        w.write_cloud(c).unwrap();
    }
    for g in &d.grasps {
        w.write_grasp(g).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn dataset_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.mcap");
    let d = tiny_dataset();
    write(&path, &d);
    let back = read_dataset(&path).unwrap();
    assert_eq!(back, d, "read back differs from what was written");
    let g = &back.grasps[0];
    let p = g.contact_points();
    for (i, c) in g.grasp.contacts.iter().enumerate() {
        assert_eq!(p[i], Point3::from(c.point));
    }
    assert_eq!(g.grasp.contacts[0].finger, "thumb");
    // Joints keep the URDF's order through the file.
    let names: Vec<&str> = g.grasp.joints.0.iter().map(|(n, _)| n.as_str()).collect();
    let model = HandModel::allegro_right();
    let want: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, want);
    // Same values, same bytes.
    let again = dir.path().join("again.mcap");
    write(&again, &back);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
}

#[test]
fn channels_describe_themselves_to_a_generic_mcap_reader() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.mcap");
    let d = tiny_dataset();
    write(&path, &d);
    let bytes = std::fs::read(&path).unwrap();

    let mut seen: BTreeMap<String, (String, String, String, usize)> = BTreeMap::new();
    let mut first_cloud: Option<serde_json::Value> = None;
    let mut first_grasp: Option<serde_json::Value> = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let s: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(s["title"], schema.name.as_str());
        let e = seen.entry(m.channel.topic.clone()).or_insert((
            schema.name.clone(),
            schema.encoding.clone(),
            m.channel.message_encoding.clone(),
            0,
        ));
        e.3 += 1;
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        // Every key of a message is a property of its schema.
        for k in v.as_object().unwrap().keys() {
            if m.channel.topic != "/meta" {
                assert!(
                    s["properties"].get(k).is_some(),
                    "{} key {k} not in schema",
                    m.channel.topic
                );
            }
        }
        if m.channel.topic == "/clouds" && first_cloud.is_none() {
            first_cloud = Some(v);
        } else if m.channel.topic == "/grasps" && first_grasp.is_none() {
            first_grasp = Some(v);
        }
    }
    assert_eq!(seen["/meta"].0, META_SCHEMA_NAME);
    assert_eq!(seen["/clouds"].0, CLOUD_SCHEMA_NAME);
    assert_eq!(seen["/grasps"].0, GRASP_SCHEMA_NAME);
    assert!(seen.values().all(|s| s.2 == "json"));
    assert_eq!(seen["/meta"].3, 1);
    assert_eq!(seen["/clouds"].3, d.clouds.len());
    assert_eq!(seen["/grasps"].3, d.grasps.len());

    // The cloud is a foxglove.PointCloud: x, y, z, normals as float64 fields, base64 data,
    // decoded here by hand from the message alone.
    let c = first_cloud.unwrap();
    assert_eq!(c["frame_id"], "world");
    assert_eq!(c["point_stride"], 48);
    let fields: Vec<(String, u64, u64)> = c["fields"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["name"].as_str().unwrap().to_string(),
                f["offset"].as_u64().unwrap(),
                f["type"].as_u64().unwrap(),
            )
        })
        .collect();
    let names = ["x", "y", "z", "normal_x", "normal_y", "normal_z"];
    for (i, n) in names.iter().enumerate() {
        assert_eq!(fields[i], (n.to_string(), 8 * i as u64, 8));
    }
    use base64::Engine;
    let data = base64::engine::general_purpose::STANDARD
        .decode(c["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(data.len(), 48 * d.clouds[0].points.len());
    let y5 = f64::from_le_bytes(data[48 * 5 + 8..48 * 5 + 16].try_into().unwrap());
    assert_eq!(y5, d.clouds[0].points[5].y);
    let nz5 = f64::from_le_bytes(data[48 * 5 + 40..48 * 5 + 48].try_into().unwrap());
    assert_eq!(nz5, d.clouds[0].normals[5].z);

    // A grasp message stands alone: spec grasp keys plus the dataset's.
    let g = first_grasp.unwrap();
    for k in [
        "wrist",
        "joints",
        "contacts",
        "metrics",
        "certified",
        "seconds",
        "object",
        "friction",
        "rest_pose",
        "cloud_id",
        "assignment",
    ] {
        assert!(g.get(k).is_some(), "grasp message lacks `{k}`");
    }
    for k in ["name", "mesh", "mesh_to_object", "pose"] {
        assert!(g["object"].get(k).is_some(), "object block lacks `{k}`");
    }

    // Chunked and zstd-compressed.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert!(!summary.chunk_indexes.is_empty());
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    let uncompressed: u64 = summary
        .chunk_indexes
        .iter()
        .map(|c| c.uncompressed_size)
        .sum();
    let compressed: u64 = summary
        .chunk_indexes
        .iter()
        .map(|c| c.compressed_size)
        .sum();
    assert!(compressed < uncompressed, "{compressed} vs {uncompressed}");
}

#[test]
fn an_unfinished_writer_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("never.mcap");
    {
        let mut w = DatasetWriter::new(&path).unwrap();
        w.write_meta(&serde_json::json!({"a": 1})).unwrap();
        w.write_cloud(&cloud(0, "x", 0, 10, 3)).unwrap();
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An existing file is left as it was until `finish`.
    std::fs::write(&path, b"old").unwrap();
    let mut w = DatasetWriter::new(&path).unwrap();
    w.write_meta(&serde_json::json!({"a": 1})).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    w.finish().unwrap();
    assert_eq!(read_dataset(&path).unwrap().meta["a"], 1);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn bad_records_and_files_are_errors_that_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let mut w = DatasetWriter::new(&path).unwrap();
    let mut c = cloud(3, "005_tomato_soup_can", 0, 10, 4);
    c.points[4].x = Real::NAN;
    let e = w.write_cloud(&c).unwrap_err().to_string();
    assert!(
        e.contains("bad.mcap") && e.contains("cloud 3") && e.contains("point 4"),
        "{e}"
    );
    let mut c = cloud(3, "005_tomato_soup_can", 0, 10, 4);
    c.normals.pop();
    let e = w.write_cloud(&c).unwrap_err().to_string();
    assert!(e.contains("10 points but 9 normals"), "{e}");
    let mut c = cloud(3, "005_tomato_soup_can", 0, 10, 4);
    c.normals[2] *= 2.0;
    let e = w.write_cloud(&c).unwrap_err().to_string();
    assert!(e.contains("normal 2") && e.contains("not 1"), "{e}");
    let mut g = tiny_dataset().grasps.remove(0);
    g.grasp.contacts[1].force[2] = Real::INFINITY;
    let e = w.write_grasp(&g).unwrap_err().to_string();
    assert!(e.contains("contacts[1] (index).force"), "{e}");
    let e = w
        .write_meta(&serde_json::json!([1, 2]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("/meta"), "{e}");
    drop(w);

    // A truncated file, a missing file, a file without /meta, a grasp without its cloud.
    let good = dir.path().join("good.mcap");
    let d = tiny_dataset();
    write(&good, &d);
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_dataset(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.mcap"), "{e}");
    let e = read_dataset(&dir.path().join("missing.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.mcap"), "{e}");
    let no_meta = dir.path().join("no_meta.mcap");
    let mut w = DatasetWriter::new(&no_meta).unwrap();
    w.write_cloud(&d.clouds[0]).unwrap();
    w.finish().unwrap();
    let e = read_dataset(&no_meta).unwrap_err().to_string();
    assert!(e.contains("no /meta"), "{e}");
    let orphan = dir.path().join("orphan.mcap");
    let mut w = DatasetWriter::new(&orphan).unwrap();
    w.write_meta(&d.meta).unwrap();
    w.write_cloud(&d.clouds[0]).unwrap();
    w.write_grasp(&d.grasps[1]).unwrap();
    w.finish().unwrap();
    let e = read_dataset(&orphan).unwrap_err().to_string();
    assert!(e.contains("refers to cloud 1"), "{e}");
    // An unwritable folder fails at `new`, naming the target.
    let e = DatasetWriter::new(Path::new("/nonexistent-dir/x.mcap"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("/nonexistent-dir/x.mcap"), "{e}");
}
