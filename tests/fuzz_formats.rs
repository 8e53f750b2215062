//! Fuzzing the hand, grasp, dataset and model files: thousands of seeded variants of a valid
//! file each, every one `Ok` or a typed error, never a panic, with a bounded allocation peak.

mod fuzz_common;

use dexgrasp::dataset::mcap_io::read_dataset_from;
use dexgrasp::dataset::{
    records, CloudRecord, DatasetError, DatasetGrasp, DatasetWriter, RecordError,
};
use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::json::{self, GraspRecord, GraspsFile, GraspsFileError};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::{HandConfig, HandError, HandModel};
use dexgrasp::math::{Iso3, Point3, Vec3};
use dexgrasp::model::store::parse_model_file;
use dexgrasp::model::ModelError;
use fuzz_common::{fuzz, CountingAlloc};
use std::path::Path;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const URDF: &str = include_str!("../data/hands/allegro_right/allegro_right.urdf");
const SPEC: &str = include_str!("../data/hands/allegro_right/hand.toml");
const MODEL_CONFIG: &str = include_str!("../data/model/config.json");

/// Held for a whole test: the allocation peak is process-wide, so another test's setup (a
/// catalogue object's field) must not run while a variant is measured.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Variants per format.
const COUNT: usize = 10_000;
/// Allocation bound per variant: the valid files are a few kB.
const MAX_BYTES: usize = 64 << 20;

fn text(v: &[u8]) -> String {
    String::from_utf8_lossy(v).into_owned()
}

/// The hand loads from text; `HandError` is the only way to fail.
fn hand(urdf: &str, spec: &str) -> bool {
    let r: Result<HandModel, HandError> =
        HandModel::from_strings(urdf, "fuzz.urdf", spec, "fuzz.toml");
    r.is_ok()
}

#[test]
fn urdf_variants_load_or_fail_with_a_hand_error() {
    let _serial = serial();
    let parsed = fuzz("urdf", &[URDF.as_bytes()], 15, COUNT, MAX_BYTES, |v| {
        hand(&text(v), SPEC)
    });
    // About one variant in ten still gives a usable hand (measured: 976 of 10,000), so the
    // loader is exercised past the XML parser.
    assert!(
        parsed > COUNT / 20 && parsed < COUNT,
        "{parsed} of {COUNT} parsed"
    );
}

#[test]
fn fingertip_spec_variants_load_or_fail_with_a_hand_error() {
    let _serial = serial();
    let parsed = fuzz("spec", &[SPEC.as_bytes()], 16, COUNT, MAX_BYTES, |v| {
        hand(URDF, &text(v))
    });
    assert!(
        parsed > COUNT / 20 && parsed < COUNT,
        "{parsed} of {COUNT} parsed"
    );
}

/// A small `grasps.json`: two certified-or-not grasps of the soup can.
fn grasps_json() -> String {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let scene = Scene::new(&model, &object, Iso3::translation(0.0, 0.0, 0.03285));
    let cfg = CertifyConfig::for_scene(&scene);
    let grasps: Vec<GraspRecord> = [
        Iso3::new(Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.3, -2.0, 0.5)),
        Iso3::new(Vec3::new(0.1, 0.05, 0.2), Vec3::new(-1.0, 0.2, 0.1)),
    ]
    .iter()
    .map(|w| {
        let q = HandConfig::neutral(&model, *w);
        let cert = certify(&scene, &q, &cfg).unwrap();
        GraspRecord::from_certificate(&scene, &q, &cert, 0.0)
    })
    .collect();
    let file = GraspsFile::new(&scene, 0.5, grasps);
    let dir = std::env::temp_dir().join(format!("dexgrasp-fuzz-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("grasps.json");
    json::write_atomic(&path, &file).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    text
}

#[test]
fn grasps_json_variants_parse_or_fail_with_a_grasps_file_error() {
    let _serial = serial();
    let valid = grasps_json();
    let path = Path::new("fuzz/grasps.json");
    assert!(json::parse(&valid, path).is_ok());
    let parsed = fuzz(
        "grasps_json",
        &[valid.as_bytes()],
        17,
        COUNT,
        MAX_BYTES,
        |v| {
            let r: Result<GraspsFile, GraspsFileError> = json::parse(&text(v), path);
            r.is_ok()
        },
    );
    assert!(
        parsed > COUNT / 50 && parsed < COUNT,
        "{parsed} of {COUNT} parsed"
    );
}

/// A small dataset MCAP: meta, two clouds, two grasps.
fn dataset_mcap() -> Vec<u8> {
    let cloud = |cloud_id: u32, rest_pose: usize| CloudRecord {
        cloud_id,
        object: "005_tomato_soup_can".into(),
        rest_pose,
        points: (0..16)
            .map(|i| Point3::new(0.01 * i as f64, 0.02, 0.03 + 0.001 * i as f64))
            .collect(),
        normals: (0..16)
            .map(|i| Vec3::new(1.0, 0.1 * i as f64, 0.2).normalize())
            .collect(),
        camera: None,
    };
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let scene = Scene::new(&model, &object, Iso3::translation(0.0, 0.0, 0.03285));
    let cfg = CertifyConfig::for_scene(&scene);
    let q = HandConfig::neutral(
        &model,
        Iso3::new(Vec3::new(0.0, 0.0, 0.3), Vec3::new(0.3, -2.0, 0.5)),
    );
    let cert = certify(&scene, &q, &cfg).unwrap();
    let record = GraspRecord::from_certificate(&scene, &q, &cert, 0.0);
    let dir = std::env::temp_dir().join(format!("dexgrasp-fuzz-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("d.mcap");
    let mut w = DatasetWriter::new(&path).unwrap();
    w.write_meta(&serde_json::json!({"schema": "dexgrasp.dataset/1", "seed": 7}))
        .unwrap();
    for c in [cloud(0, 0), cloud(1, 1)] {
        w.write_cloud(&c).unwrap();
    }
    for i in 0..2 {
        w.write_grasp(&DatasetGrasp {
            cloud_id: i as u32,
            view_clouds: vec![],
            object: "005_tomato_soup_can".into(),
            rest_pose: i,
            assignment: [i, 17, 101],
            friction: 0.3,
            grasp: record.clone(),
        })
        .unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    bytes
}

/// Byte-level variants of a whole dataset file. Without `dataset::mcap_check`'s walk, a corrupt
/// string length makes the `mcap` crate size a buffer of up to 4 GiB from it, and this test
/// fails within its first thousand variants.
#[test]
fn dataset_mcap_file_variants_read_or_fail_with_a_dataset_error() {
    let _serial = serial();
    let valid = dataset_mcap();
    let parsed = fuzz("dataset_mcap", &[&valid], 17, COUNT, MAX_BYTES, |v| {
        let r: Result<_, DatasetError> = read_dataset_from(v, Path::new("fuzz/d.mcap"));
        r.is_ok()
    });
    assert!(parsed > 0 && parsed < COUNT, "{parsed} of {COUNT} parsed");
}

/// A string whose length prefix claims far more than its record holds is refused by name.
#[test]
fn a_huge_string_length_in_a_record_is_named() {
    let _serial = serial();
    let mut valid = dataset_mcap();
    // The header record follows the 8 magic bytes: opcode, u64 length, then `profile`.
    assert_eq!(valid[8], 0x01);
    valid[17..21].copy_from_slice(&0xc000_0000u32.to_le_bytes());
    let e = read_dataset_from(&valid, Path::new("fuzz/d.mcap")).unwrap_err();
    let s = e.to_string();
    assert!(matches!(e, DatasetError::Invalid { .. }), "{s}");
    assert!(
        s.contains("field `profile`") && s.contains("3221225472 bytes"),
        "{s}"
    );
}

#[test]
fn dataset_mcap_file_reads_from_memory() {
    let _serial = serial();
    let valid = dataset_mcap();
    let d = read_dataset_from(valid.as_slice(), Path::new("fuzz/d.mcap")).unwrap();
    assert_eq!((d.clouds.len(), d.grasps.len()), (2, 2));
    // A chunk length far beyond the record limit is an error, not a 2⁶⁴-byte buffer.
    let truncated = &valid[..valid.len() / 2];
    let r: Result<_, DatasetError> = read_dataset_from(truncated, Path::new("fuzz/d.mcap"));
    assert!(r.is_err());
}

/// The dataset's message payloads (what the MCAP chunks carry), decoded by the same functions
/// `read_dataset` calls.
#[test]
fn dataset_message_variants_decode_or_fail_with_a_record_error() {
    let _serial = serial();
    let valid = dataset_mcap();
    let d = read_dataset_from(valid.as_slice(), Path::new("fuzz/d.mcap")).unwrap();
    let object = records::default_object_block("005_tomato_soup_can");
    let cloud = records::encode_cloud(&d.clouds[0]).unwrap();
    let grasp = records::encode_grasp(&d.grasps[0], &object).unwrap();
    let meta = serde_json::to_vec(&d.meta).unwrap();
    let parsed = fuzz(
        "dataset_messages",
        &[&cloud, &grasp, &meta],
        18,
        COUNT,
        MAX_BYTES,
        |v| {
            let r: [Result<(), RecordError>; 3] = [
                records::decode_cloud(v).map(drop),
                records::decode_grasp(v).map(drop),
                records::decode_meta(v).map(drop),
            ];
            r.iter().any(|r| r.is_ok())
        },
    );
    assert!(
        parsed > COUNT / 50 && parsed < COUNT,
        "{parsed} of {COUNT} parsed"
    );
}

#[test]
fn model_config_variants_parse_or_fail_with_a_model_error() {
    let _serial = serial();
    let path = Path::new("fuzz/config.json");
    assert!(parse_model_file(MODEL_CONFIG, path).is_ok());
    let parsed = fuzz(
        "model_config",
        &[MODEL_CONFIG.as_bytes()],
        19,
        COUNT,
        MAX_BYTES,
        |v| {
            let r: Result<_, ModelError> = parse_model_file(&text(v), path);
            r.is_ok()
        },
    );
    assert!(
        parsed > COUNT / 50 && parsed < COUNT,
        "{parsed} of {COUNT} parsed"
    );
}
