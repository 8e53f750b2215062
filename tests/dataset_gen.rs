//! gen_dataset end to end on a tiny configuration (one object, one rest pose, a few IK
//! attempts): the same bytes for 1 and 2 threads and for shards merged; a killed run resumed
//! gives the uninterrupted run's bytes; bad input fails before any work.

use dexgrasp::dataset::read_dataset;
use dexgrasp::dataset::units::{journal_dir, Shard};
use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::pipeline::gen_dataset::{self, GenConfig, Preset, RunOptions};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn tiny() -> GenConfig {
    GenConfig {
        objects: vec!["tomato_soup_can".into()],
        points: 48,
        cloud_points: 64,
        rest_poses: Some(1),
        max_ik_per_pose: Some(4),
        max_grasps_per_pose: Some(2),
        unit_attempts: 1,
        // Determinism and resume are under test here, not the margin: with four attempts a
        // margin threshold would leave nothing to compare.
        refine: dexgrasp::optimisation::RefineConfig {
            certificate: dexgrasp::grasp::certify::CertifyOptions {
                min_margin: 0.0,
                ..Default::default()
            },
            ..Default::default()
        },
        ..GenConfig::preset(Preset::Default)
    }
}

fn run(
    config: &GenConfig,
    out: &Path,
    threads: usize,
    shard: Option<Shard>,
) -> gen_dataset::GenReport {
    let opts = RunOptions {
        out: out.to_path_buf(),
        threads: Some(threads),
        shard,
    };
    gen_dataset::run(config, &HandModel::allegro_right(), &opts, &|_| {}).unwrap()
}

/// Runs `config` in `dir` with 1 and 2 threads, and as shards 0/2 (1 thread) and 1/2
/// (2 threads) merged in reverse order, asserting the same bytes each way; the 1-thread
/// run's report and file, and shard 0's file.
fn same_bytes_on_threads_and_shards(
    config: &GenConfig,
    dir: &Path,
) -> (gen_dataset::GenReport, PathBuf, PathBuf) {
    let one = dir.join("one.mcap");
    let report = run(config, &one, 1, None);
    let two = dir.join("two.mcap");
    run(config, &two, 2, None);
    let bytes = std::fs::read(&one).unwrap();
    assert_eq!(bytes, std::fs::read(&two).unwrap(), "1 thread vs 2 threads");
    let s0 = dir.join("s0.mcap");
    let s1 = dir.join("s1.mcap");
    run(config, &s0, 1, Some(Shard { index: 0, count: 2 }));
    run(config, &s1, 2, Some(Shard { index: 1, count: 2 }));
    let merged = dir.join("merged.mcap");
    gen_dataset::merge(&[s1, s0.clone()], &merged).unwrap();
    assert_eq!(
        bytes,
        std::fs::read(&merged).unwrap(),
        "merged shards vs one process"
    );
    (report, one, s0)
}

#[test]
fn same_bytes_for_any_thread_count_and_for_merged_shards() {
    let dir = tempfile::tempdir().unwrap();
    let config = tiny();
    // Shards 0/2 and 1/2 (in two calls), merged in either order: the same bytes.
    let (report, one, s0) = same_bytes_on_threads_and_shards(&config, dir.path());
    assert!(
        !journal_dir(&one).exists(),
        "the journal is removed once the file is in place"
    );

    // The content is real: certified grasps on the cloud of the pose, counts that add up.
    let d = read_dataset(&one).unwrap();
    // The complete cloud first (id 0, the face on the table left out, as infer observes a
    // mesh), then the camera views (ids after it, each with its camera).
    assert_eq!(
        d.clouds.len(),
        1 + config.views,
        "no view came out empty here"
    );
    let complete = &d.clouds[0];
    assert_eq!((complete.cloud_id, complete.camera.is_none()), (0, true));
    assert!(complete.points.len() > 48 && complete.points.len() <= 64);
    assert!(complete.points.iter().all(|p| p.z >= 0.002));
    let view_ids: Vec<u32> = d.clouds[1..].iter().map(|c| c.cloud_id).collect();
    assert_eq!(view_ids, (1..=config.views as u32).collect::<Vec<_>>());
    for v in &d.clouds[1..] {
        assert!(v.camera.is_some() && !v.points.is_empty() && v.points.len() <= 64);
    }
    for g in &d.grasps {
        assert_eq!((g.cloud_id, &g.view_clouds), (0, &view_ids));
    }
    assert!(
        !d.grasps.is_empty(),
        "no certified grasp: {:?}",
        report.objects
    );
    assert!(d.grasps.len() <= 2, "the cap of 2 grasps per pose");
    let o = &d.meta["objects"][0];
    assert_eq!(o["name"], "005_tomato_soup_can");
    assert_eq!(o["grasps"].as_u64().unwrap(), d.grasps.len() as u64);
    let t = &o["triples"];
    let stage = |k: &str| t[k].as_u64().unwrap();
    assert!(stage("enumerated") >= stage("distance") && stage("distance") >= stage("friction"));
    assert!(stage("friction") >= stage("span") && stage("qp_tested") >= stage("qp"));
    let certified = o["ik"]["certified"].as_u64().unwrap()
        + o["ik"]["neighbours_certified"].as_u64().unwrap_or(0);
    assert!(certified >= d.grasps.len() as u64);

    // Every grasp re-certifies from its configuration alone, on the rest pose it names.
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    for g in &d.grasps {
        assert!(g.grasp.certified);
        assert_eq!(g.grasp.seconds, 0.0);
        let pose = d.meta["objects"][0]["poses"][0]["pose"].clone();
        let pose: dexgrasp::grasp::json::PoseRecord = serde_json::from_value(pose).unwrap();
        let scene = Scene::new(&model, &object, pose.to_iso().unwrap());
        let q = g.grasp.to_config(&names).unwrap();
        let cfg = CertifyConfig::for_scene(&scene).with_options(&config.refine.certificate);
        let cert = certify(&scene, &q, &cfg).unwrap();
        assert!(cert.certified, "{:?}", cert.failures);
        // Same J up to the pose's round trip through the file (unit quaternion, 1e-16 level).
        let (a, b) = (
            cert.metrics.wrench_residual,
            g.grasp.metrics.wrench_residual,
        );
        assert!((a - b).abs() <= 1e-12, "J {a} vs {b}");
    }

    // A missing shard or a shard of another configuration is refused.
    let e = gen_dataset::merge(std::slice::from_ref(&s0), &dir.path().join("m2.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("shard 1/2 is missing"), "{e}");
    // Read as a dataset (e.g. by `train`), a shard is refused with the merge to run, rather
    // than looking empty: its grasps are in per-unit messages.
    let e = read_dataset(&s0).unwrap_err().to_string();
    assert!(
        e.contains("s0.mcap") && e.contains("gen_dataset merge"),
        "{e}"
    );
    let other = dir.path().join("other.mcap");
    run(
        &GenConfig {
            seed: 9,
            max_ik_per_pose: Some(1),
            ..config.clone()
        },
        &other,
        1,
        Some(Shard { index: 1, count: 2 }),
    );
    let e = gen_dataset::merge(&[s0, other], &dir.path().join("m3.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("different configuration"), "{e}");
}

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_gen_dataset"))
}

fn tiny_args(out: &Path) -> Vec<String> {
    [
        "--objects",
        "tomato_soup_can",
        "--points",
        "48",
        "--cloud-points",
        "64",
        "--rest-poses",
        "1",
        "--max-ik-per-pose",
        "6",
        "--max-grasps-per-pose",
        "6",
        "--unit-attempts",
        "1",
        // Without a flood the cap is reached only after several units: the kill lands
        // between them.
        "--neighbours",
        "0",
        "--threads",
        "1",
        "--out",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([out.display().to_string()])
    .collect()
}

fn units_done(out: &Path) -> usize {
    std::fs::read_dir(journal_dir(out)).map_or(0, |d| {
        d.filter_map(Result::ok)
            .filter(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with("unit-") && n.ends_with(".json")
            })
            .count()
    })
}

#[test]
fn a_killed_run_resumes_to_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.mcap");
    let st = Command::new(bin()).args(tiny_args(&full)).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );

    let out = dir.path().join("killed.mcap");
    let mut child = Command::new(bin())
        .args(tiny_args(&out))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while units_done(&out) < 2 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it was killed"
        );
        assert!(t0.elapsed() < Duration::from_secs(120), "no unit finished");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let done = units_done(&out);
    assert!((2..6).contains(&done), "{done} units journaled");
    assert!(!out.exists(), "no output before the run finishes");

    // Another configuration does not reuse the journal.
    let mut other = tiny_args(&out);
    other.extend(["--seed".into(), "5".into()]);
    let st = Command::new(bin()).args(&other).output().unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("different configuration"), "{err}");

    let st = Command::new(bin()).args(tiny_args(&out)).output().unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let stdout = String::from_utf8_lossy(&st.stdout);
    assert!(
        stdout.contains(&format!("{} resumed from the journal", done)),
        "{stdout}"
    );
    assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&out).unwrap());
    assert!(!journal_dir(&out).exists());
}

#[test]
fn unknown_objects_list_the_valid_names() {
    let st = Command::new(bin())
        .args([
            "--objects",
            "tomato_soup_can,teapot",
            "--out",
            "/tmp/never.mcap",
        ])
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("unknown object `teapot`"), "{err}");
    for n in [
        "003_cracker_box",
        "006_mustard_bottle",
        "010_potted_meat_can",
    ] {
        assert!(err.contains(n), "{err}");
    }
}

#[test]
fn an_unwritable_output_fails_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a_file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("dataset.mcap");
    // The full default preset would plan six objects for tens of seconds first.
    let t0 = Instant::now();
    let st = Command::new(bin())
        .args(["--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "failed only after {:?}",
        t0.elapsed()
    );
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains(out.to_str().unwrap()), "{err}");
    let st = Command::new(bin())
        .args(["--shard", "2/2", "--out", "/tmp/x.mcap"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(!st.status.success() && err.contains("0 ≤ K < N"), "{err}");
}

#[test]
fn a_failing_unit_leaves_the_others_journaled_and_a_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let config = tiny();
    let full = dir.path().join("full.mcap");
    run(&config, &full, 2, None);

    let out = dir.path().join("faulty.mcap");
    let opts = RunOptions {
        out: out.clone(),
        threads: Some(2),
        shard: None,
    };
    let hand = HandModel::allegro_right();
    let report = gen_dataset::run_with_failing_unit(&config, &hand, &opts, &|_| {}, 0).unwrap();
    assert_eq!(report.units_failed.len(), 1, "{:?}", report.units_failed);
    let f = &report.units_failed[0];
    assert_eq!(
        (f.object.as_str(), f.cloud_id, f.unit),
        ("005_tomato_soup_can", 0, 0)
    );
    assert!(f.message.contains("injected fault"), "{f}");
    assert!(report.run_line(false).contains("1 FAILED"));
    assert!(!out.exists(), "no output while a unit is missing");
    // Unit 0 is missing, so no later unit can be skipped as redundant: all others ran.
    assert_eq!(report.units_run, report.units_planned - 1);
    assert_eq!(units_done(&out), report.units_planned - 1);

    let report = run(&config, &out, 2, None);
    assert!(report.units_failed.is_empty());
    assert_eq!(report.units_resumed, report.units_planned - 1);
    assert_eq!(std::fs::read(&full).unwrap(), std::fs::read(&out).unwrap());
    assert!(!journal_dir(&out).exists());
}

#[test]
fn camera_views_lie_on_the_surface_facing_their_cameras_and_train_draws_on_them() {
    let dir = tempfile::tempdir().unwrap();
    let config = GenConfig {
        views: 3,
        cloud_points: 400,
        ..tiny()
    };
    let out = dir.path().join("views.mcap");
    run(&config, &out, 2, None);
    let d = read_dataset(&out).unwrap();
    assert_eq!(d.clouds.len(), 4);
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let pose = d.meta["objects"][0]["poses"][0]["pose"].clone();
    let pose: dexgrasp::grasp::json::PoseRecord = serde_json::from_value(pose).unwrap();
    let body_to_world = pose.to_iso().unwrap();
    let centre = body_to_world * object.com;
    let sigma = config.view.intrinsics.depth_noise;
    for v in &d.clouds[1..] {
        let camera = v.camera.as_ref().unwrap().to_iso().unwrap();
        let eye = dexgrasp::math::Point3::from(camera.translation.vector);
        let (dist, el) = (
            (eye - centre).norm(),
            ((eye.z - centre.z) / (eye - centre).norm()).asin(),
        );
        assert!(dist >= config.view.distance.0 - 1e-9 && dist <= config.view.distance.1 + 1e-9);
        assert!(el >= config.view.elevation.0 - 1e-9 && el <= config.view.elevation.1 + 1e-9);
        assert!(
            v.points.len() > 100 && v.points.len() <= 400,
            "{}",
            v.points.len()
        );
        for (p, n) in v.points.iter().zip(&v.normals) {
            // On the surface to within the depth noise (5σ), on the side facing the camera.
            let body = body_to_world.inverse_transform_point(p);
            let sd = object.sdf.query(&body).distance;
            assert!(sd.abs() < 5.0 * sigma + 1e-6, "{sd}");
            assert!(n.dot(&(eye - p)) > 0.0);
        }
    }
    let train = dexgrasp::model::data::load_datasets(&[out]).unwrap();
    assert_eq!(train.clouds.len(), 4);
    assert!(train.grasps.iter().all(|g| g.views == vec![1, 2, 3]));
}

#[test]
fn screening_gives_the_full_ik_to_one_planned_attempt_in_screen() {
    let dir = tempfile::tempdir().unwrap();
    let screened = GenConfig {
        screen: 3,
        max_grasps_per_pose: None,
        ..tiny()
    };
    let r = run(&screened, &dir.path().join("s.mcap"), 2, None);
    let ik = &r.objects[0].ik;
    // Four units of one full attempt each, from three planned attempts per unit.
    assert_eq!((ik.screened, ik.attempts), (12, 4));
    let plain = GenConfig {
        screen: 1,
        ..screened
    };
    let r = run(&plain, &dir.path().join("p.mcap"), 2, None);
    let ik = &r.objects[0].ik;
    assert_eq!((ik.screened, ik.attempts), (4, 4));
}

/// [`tiny`] with 96 candidates, no grasp cap and a flood of up to `neighbours` per certified
/// planned attempt.
fn flooding(neighbours: usize) -> GenConfig {
    GenConfig {
        points: 96,
        max_grasps_per_pose: None,
        neighbours,
        ..tiny()
    }
}

#[test]
fn neighbours_add_distinct_certified_assignments_with_the_same_bytes_on_any_threads() {
    let dir = tempfile::tempdir().unwrap();
    let config = flooding(6);
    let (r, one, _) = same_bytes_on_threads_and_shards(&config, dir.path());

    let ik = &r.objects[0].ik;
    assert!(ik.certified > 0 && ik.neighbours > 0, "{ik:?}");
    assert!(ik.neighbours <= 6 * ik.certified, "{ik:?}");
    assert!(
        ik.neighbours_certified > 0,
        "no neighbour certified: {ik:?}"
    );
    let d = read_dataset(&one).unwrap();
    assert_eq!(
        d.grasps.len() as u64,
        ik.certified + ik.neighbours_certified
    );
    let mut seen = std::collections::HashSet::new();
    for g in &d.grasps {
        assert!(seen.insert(g.assignment), "{:?} twice", g.assignment);
    }
    // Each neighbour moves one finger of a grasp before it in the file (the grasp it was
    // reached from).
    let moved_one = |a: &[usize; 3], b: &[usize; 3]| (0..3).filter(|&f| a[f] != b[f]).count() == 1;
    let with_parent = d
        .grasps
        .iter()
        .enumerate()
        .filter(|(i, g)| {
            d.grasps[..*i]
                .iter()
                .any(|p| moved_one(&p.assignment, &g.assignment))
        })
        .count() as u64;
    assert!(
        with_parent >= ik.neighbours_certified,
        "{with_parent} {ik:?}"
    );
    let o = &d.meta["objects"][0]["ik"];
    assert_eq!(
        o["neighbours_certified"].as_u64(),
        Some(ik.neighbours_certified)
    );
    // Neighbour grasps are certified like the others: recomputed from the configuration.
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    let pose = d.meta["objects"][0]["poses"][0]["pose"].clone();
    let pose: dexgrasp::grasp::json::PoseRecord = serde_json::from_value(pose).unwrap();
    let scene = Scene::new(&model, &object, pose.to_iso().unwrap());
    let cfg = CertifyConfig::for_scene(&scene).with_options(&config.refine.certificate);
    for g in &d.grasps {
        let cert = certify(&scene, &g.grasp.to_config(&names).unwrap(), &cfg).unwrap();
        assert!(cert.certified, "{:?}: {:?}", g.assignment, cert.failures);
    }
}

/// With neighbours, a unit stops at the pose's cap: the capped file holds exactly the first
/// grasps of the uncapped one, and fewer neighbours were tried for them.
#[test]
fn a_cap_ends_the_flood_without_changing_the_grasps_written() {
    let dir = tempfile::tempdir().unwrap();
    let config = flooding(8);
    let full = dir.path().join("full.mcap");
    let r_full = run(&config, &full, 2, None);
    let cap = 3;
    let capped = dir.path().join("capped.mcap");
    let r_cap = run(
        &GenConfig {
            max_grasps_per_pose: Some(cap),
            ..config
        },
        &capped,
        2,
        None,
    );
    let (full, capped) = (read_dataset(&full).unwrap(), read_dataset(&capped).unwrap());
    assert!(full.grasps.len() > cap, "{} grasps", full.grasps.len());
    let assignments = |d: &[dexgrasp::dataset::records::DatasetGrasp]| -> Vec<[usize; 3]> {
        d.iter().map(|g| g.assignment).collect()
    };
    assert_eq!(
        assignments(&capped.grasps),
        assignments(&full.grasps[..cap])
    );
    let (f, c) = (&r_full.objects[0].ik, &r_cap.objects[0].ik);
    assert!(c.neighbours < f.neighbours, "capped {c:?}, full {f:?}");
}
