//! The reject-and-resample loop of `infer --model` (pipeline::plan_grasps) on the soup can,
//! with a scripted proposer: failures are rejected and counted, duplicates are set aside, the
//! repeats per grasp add up, and every accepted grasp re-certifies from its written record.

mod common;

use dexgrasp::geometry::object::Object;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Point3, Real};
use dexgrasp::pipeline::plan_grasps::{plan, PlacementProposer, PlanConfig};

/// Returns a fixed script of placements, whatever the seed, and records the seeds asked for.
struct Scripted {
    script: Vec<[Point3; 3]>,
    seeds: Vec<u64>,
}

impl PlacementProposer for Scripted {
    fn propose(&mut self, count: usize, seed: u64) -> dexgrasp::Result<Vec<[Point3; 3]>> {
        self.seeds.push(seed);
        Ok(self.script.iter().cycle().take(count).copied().collect())
    }
}

fn ring(scene: &Scene, degrees: [Real; 3]) -> [Point3; 3] {
    degrees.map(|d| {
        let t = d.to_radians();
        scene.body_to_world
            * (scene.object.com + nalgebra::Vector3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin()))
    })
}

#[test]
fn rejects_resamples_keeps_distinct_certified_grasps_and_reports_the_run() {
    let model = HandModel::allegro_right();
    let (object, upright) = common::upright_soup_can();
    let scene = Scene::new(&model, &object, upright);
    let nan = Point3::new(Real::NAN, 0.0, 0.0);
    let mut proposer = Scripted {
        script: vec![
            [nan; 3],
            ring(&scene, [-30.0, 0.0, 30.0]),
            ring(&scene, [40.0, 160.0, 280.0]),
            ring(&scene, [40.0, 160.0, 280.0]),
            ring(&scene, [200.0, 320.0, 440.0]),
        ],
        seeds: Vec::new(),
    };
    let config = PlanConfig {
        grasps: 2,
        batch: 5,
        ..PlanConfig::default()
    };
    let report = plan(&scene, &mut proposer, &config, |_, _| {}).unwrap();

    assert_eq!(proposer.seeds.len(), 1, "one batch was enough");
    assert_eq!(report.z_samples, 5);
    assert!(!report.budget_exhausted);
    assert_eq!(report.grasps.len(), 2);
    assert_eq!(report.rejections.errors, 1, "the NaN placement");
    assert_eq!(
        report.rejections.ik + report.rejections.certify,
        1,
        "the one-sided placement: {:?}",
        report.rejections
    );
    assert_eq!(report.rejections.duplicate, 1, "the same ring again");
    assert_eq!(report.certified, 3);
    // Repeats since the previous accepted grasp: 3 draws for the first, 2 for the second.
    let repeats: Vec<_> = report.grasps.iter().map(|g| g.z_samples).collect();
    assert_eq!(repeats, vec![3, 2]);
    assert!(report
        .grasps
        .iter()
        .all(|g| !g.spare && g.ik_solves == g.z_samples));
    // The duplicate and the 200° ring both reached the bilevel step.
    assert_eq!(report.grasps[1].bilevel_solves, 2);

    // Every accepted grasp re-certifies from the record alone.
    let names: Vec<&str> = model.joints.iter().map(|j| j.name.as_str()).collect();
    let cfg = CertifyConfig::for_scene(&scene);
    for g in &report.grasps {
        assert!(g.record.certified);
        let q = g.record.to_config(&names).unwrap();
        let cert = certify(&scene, &q, &cfg).unwrap();
        assert!(cert.certified, "{:?}", cert.failures);
    }
    // Distinct: the two accepted grasps are far apart.
    let a = &report.grasps[0].record.contacts[0].point;
    let b = &report.grasps[1].record.contacts[0].point;
    let d: Real = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<Real>().sqrt();
    assert!(d > 0.02, "{d}");

    // `--report`: the JSON says what the run did, and each grasp's proposal distance is the
    // mean distance from its proposed fingertips to its final contacts.
    let j = report.to_json();
    assert_eq!(j["schema"], "dexgrasp.infer-report/1");
    assert_eq!(j["grasps"].as_u64().unwrap() as usize, report.grasps.len());
    assert_eq!(j["samples"].as_u64().unwrap(), 5);
    assert_eq!(j["sources"]["cvae"]["samples"], j["samples"]);
    assert_eq!(j["rejections"]["errors"].as_u64().unwrap(), 1);
    let by_check = j["rejections"]["by_check"].as_object().unwrap();
    assert_eq!(by_check.len(), 10, "every check named");
    // Every rejected sample is read on the band; only those IK solved on the wrench.
    let evaluated = &j["rejections"]["by_check_evaluated"];
    let rejected = report.rejections.ik + report.rejections.certify;
    assert_eq!(evaluated["band"].as_u64().unwrap() as usize, rejected);
    assert_eq!(
        evaluated["wrench"].as_u64().unwrap() as usize,
        report.rejections.certify
    );
    let per = j["per_grasp"].as_array().unwrap();
    assert_eq!(per.len(), report.grasps.len());
    let samples: u64 = per.iter().map(|g| g["samples"].as_u64().unwrap()).sum();
    assert!(samples <= 5);
    for (g, r) in report.grasps.iter().zip(per) {
        let d: Real = g
            .placement
            .iter()
            .zip(&g.record.contacts)
            .map(|(p, c)| (p - Point3::from(c.point)).norm())
            .sum::<Real>()
            / 3.0;
        let got = r["proposal_distance_cm"].as_f64().unwrap();
        assert!((got - 100.0 * d).abs() < 1e-9 && got > 0.0, "{got} vs {d}");
        assert_eq!(r["source"], "cvae");
    }
}

#[test]
fn budget_ends_a_run_without_certified_grasps() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let scene = Scene::new(
        &model,
        &object,
        nalgebra::Isometry3::translation(0.0, 0.0, 0.2),
    );
    let nan = Point3::new(Real::NAN, 0.0, 0.0);
    let mut proposer = Scripted {
        script: vec![[nan; 3]],
        seeds: Vec::new(),
    };
    let config = PlanConfig {
        grasps: 3,
        batch: 4,
        max_samples: 10,
        ..PlanConfig::default()
    };
    let report = plan(&scene, &mut proposer, &config, |_, _| {}).unwrap();
    assert!(report.budget_exhausted);
    assert!(report.grasps.is_empty());
    assert_eq!(report.z_samples, 10);
    assert_eq!(report.rejections.errors, 10);
    assert_eq!(proposer.seeds.len(), 3, "batches of 4, 4, then 2 used of 4");
    assert_ne!(proposer.seeds[0], proposer.seeds[1]);
}

/// A batch is refined in parallel but taken in proposal order: one thread and two give the
/// same grasps, counts and repeats.
#[test]
fn the_same_grasps_for_one_thread_and_two() {
    let model = HandModel::allegro_right();
    let (object, upright) = common::upright_soup_can();
    let scene = Scene::new(&model, &object, upright);
    let script = vec![
        ring(&scene, [-30.0, 0.0, 30.0]),
        ring(&scene, [40.0, 160.0, 280.0]),
        ring(&scene, [0.0, 120.0, 240.0]),
        ring(&scene, [200.0, 320.0, 440.0]),
        ring(&scene, [10.0, 170.0, 250.0]),
        ring(&scene, [100.0, 220.0, 340.0]),
    ];
    let config = PlanConfig {
        grasps: 3,
        batch: 6,
        ..PlanConfig::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut proposer = Scripted {
            script: script.clone(),
            seeds: Vec::new(),
        };
        pool.install(|| plan(&scene, &mut proposer, &config, |_, _| {}).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert!(!one.grasps.is_empty());
    assert_eq!(
        (one.z_samples, one.certified, one.rejections.by_check),
        (two.z_samples, two.certified, two.rejections.by_check)
    );
    assert_eq!(one.grasps.len(), two.grasps.len());
    for (a, b) in one.grasps.iter().zip(&two.grasps) {
        assert_eq!(a.config.joints, b.config.joints);
        assert_eq!(a.config.wrist, b.config.wrist);
        assert_eq!(
            (a.z_samples, a.ik_solves, a.bilevel_solves, a.spare),
            (b.z_samples, b.ik_solves, b.bilevel_solves, b.spare)
        );
        let (mut ra, mut rb) = (a.record.clone(), b.record.clone());
        (ra.seconds, rb.seconds) = (0.0, 0.0);
        assert_eq!(ra, rb);
    }
}
