//! `infer --proposer analytic|mixed` (pipeline::proposers): the dataset generator's pruning
//! chain run on the observed cloud of a real scan certifies grasps where the CVAE seldom
//! does, mixed runs bring it in when the primary certifies nothing, the report counts each
//! source, and the grasps do not depend on the thread count.

mod common;

use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::grasp::certify::{certify, CertifyConfig, CertifyOptions};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Point3, Real};
use dexgrasp::pipeline::plan_grasps::{
    observed_cloud, plan_sources, PlacementProposer, PlanConfig, PlanReport, Proposers,
    TaggedProposer,
};
use dexgrasp::pipeline::proposers::{AnalyticConfig, AnalyticProposer, MixPolicy, ProposalSource};
use std::process::Command;

fn sugar_box() -> Object {
    Object::from_catalogue("004_sugar_box", Some(&common::ycb_dir())).unwrap()
}

/// Every grasp re-certifies from its record; the per-source counts add up to the totals and
/// every grasp names one of the sources.
fn check_report(scene: &Scene, report: &PlanReport) {
    let names: Vec<&str> = scene.model.joints.iter().map(|j| j.name.as_str()).collect();
    let cfg = CertifyConfig::for_scene(scene);
    for g in &report.grasps {
        let q = g.record.to_config(&names).unwrap();
        let cert = certify(scene, &q, &cfg).unwrap();
        assert!(cert.certified, "{:?}", cert.failures);
    }
    let j = report.to_json();
    let sources = j["sources"].as_object().unwrap();
    let sum = |k: &str| -> u64 { sources.values().map(|s| s[k].as_u64().unwrap()).sum() };
    assert_eq!(sum("samples"), j["samples"].as_u64().unwrap());
    assert_eq!(sum("certified"), j["certified"].as_u64().unwrap());
    for g in j["per_grasp"].as_array().unwrap() {
        let s = g["source"].as_str().unwrap();
        assert!(sources.contains_key(s), "{s} not in {sources:?}");
    }
}

fn mixed_run(scene: &Scene, config: &PlanConfig) -> PlanReport {
    let mut hopeless = common::Hopeless(0);
    let mut fallback = common::default_analytic(scene);
    let proposers = Proposers {
        primary: TaggedProposer {
            source: ProposalSource::Cvae,
            proposer: &mut hopeless,
        },
        fallback: Some((
            TaggedProposer {
                source: ProposalSource::Analytic,
                proposer: &mut fallback,
            },
            MixPolicy::default(),
        )),
    };
    plan_sources(scene, proposers, config, |_, _| {}).unwrap()
}

#[test]
fn analytic_placements_certify_on_the_sugar_box() {
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    let mut proposer = common::default_analytic(&scene);
    // Enumerated when first asked for; the count stands then.
    assert_eq!(proposer.survivors(), None);
    proposer.enumerate();
    let survivors = proposer.survivors().unwrap();
    assert!(survivors > 1000, "{survivors}");
    let config = PlanConfig {
        grasps: 3,
        max_samples: 64,
        ..PlanConfig::default()
    };
    let report = common::analytic_run(&scene, &mut proposer, &config);
    assert_eq!(report.grasps.len(), 3, "{:?}", report.rejections);
    assert!(report.grasps.iter().all(|g| !g.spare));
    assert!(report
        .grasps
        .iter()
        .all(|g| g.source == ProposalSource::Analytic));
    // The CVAE certifies about 0.01 per sample here.
    assert!(
        report.certified as Real / report.z_samples as Real > 0.1,
        "{} of {}",
        report.certified,
        report.z_samples
    );
    check_report(&scene, &report);
}

#[test]
fn mixed_brings_in_analytic_placements_when_the_primary_certifies_nothing() {
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    let config = PlanConfig {
        grasps: 2,
        batch: 8,
        max_samples: 96,
        ..PlanConfig::default()
    };
    let report = mixed_run(&scene, &config);
    assert_eq!(report.grasps.len(), 2, "{:?}", report.sources);
    assert!(report
        .grasps
        .iter()
        .all(|g| g.source == ProposalSource::Analytic));
    let [primary, fallback] = report.sources[..] else {
        panic!("{:?}", report.sources)
    };
    assert_eq!(primary.source, ProposalSource::Cvae);
    assert_eq!(primary.certified, 0);
    // The warm-up batch is the primary's alone (8); after it the primary's rate (1/10 and
    // falling) against the fallback's (1/2 and up) leaves the primary at most 1 of each 8.
    assert!(primary.samples >= 8, "{primary:?}");
    assert!(
        primary.samples - 8 <= fallback.samples / 7 + 1,
        "{primary:?} {fallback:?}"
    );
    assert!(
        fallback.samples > 0 && fallback.certified >= 2,
        "{fallback:?}"
    );
    assert_eq!(report.rejections.errors, primary.samples);
    check_report(&scene, &report);

    // Both threads counts give the same run.
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| mixed_run(&scene, &config))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(
        (one.z_samples, one.certified, one.rejections.by_check),
        (two.z_samples, two.certified, two.rejections.by_check)
    );
    assert_eq!(one.sources, two.sources);
    assert_eq!(one.grasps.len(), two.grasps.len());
    for (a, b) in one.grasps.iter().zip(&two.grasps) {
        assert_eq!(a.config.joints, b.config.joints);
        assert_eq!(a.config.wrist, b.config.wrist);
        assert_eq!((a.source, a.z_samples), (b.source, b.z_samples));
        let (mut ra, mut rb) = (a.record.clone(), b.record.clone());
        (ra.seconds, rb.seconds) = (0.0, 0.0);
        assert_eq!(ra, rb);
    }
}

#[test]
fn an_exhausted_analytic_proposer_ends_the_run() {
    // Six candidates, never more, leave a dozen triples: the run stops when they are used up.
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    let config = AnalyticConfig {
        points: 6,
        max_points: 6,
        ..AnalyticConfig::default()
    };
    let mut proposer =
        AnalyticProposer::new(&scene, &points, &normals, &Default::default(), &config, 0).unwrap();
    let all = proposer.propose(10_000, 0).unwrap();
    assert!(!all.is_empty() && all.len() < 10_000, "{}", all.len());
    assert!(proposer.propose(4, 1).unwrap().is_empty());
    let mut fresh =
        AnalyticProposer::new(&scene, &points, &normals, &Default::default(), &config, 0).unwrap();
    let plan_config = PlanConfig {
        grasps: 1000,
        ..PlanConfig::default()
    };
    let report = common::analytic_run(&scene, &mut fresh, &plan_config);
    assert_eq!(report.z_samples, all.len());
    assert!(report.budget_exhausted);
}

/// Runs `infer` with `args` plus `--out` and `--report` in a fresh folder; asserts it exits
/// with `code` and returns its stdout and the parsed report.
fn infer_exiting_with(code: i32, args: &[&str]) -> (String, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grasps.json");
    let report = dir.path().join("report.json");
    let output = Command::new(env!("CARGO_BIN_EXE_infer"))
        .args(args)
        .args(["--out", out.to_str().unwrap()])
        .args(["--report", report.to_str().unwrap()])
        .env(
            dexgrasp::geometry::cache::CACHE_ENV,
            concat!(env!("CARGO_TARGET_TMPDIR"), "/derived-cache"),
        )
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert_eq!(
        output.status.code(),
        Some(code),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let j = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    (stdout, j)
}

/// [`infer_exiting_with`] success.
fn infer_with_report(args: &[&str]) -> (String, serde_json::Value) {
    infer_exiting_with(0, args)
}

#[test]
fn infer_proposer_analytic_needs_no_model_and_reports_its_source() {
    let ycb = common::ycb_dir();
    let (stdout, j) = infer_with_report(&[
        "--object",
        "009_gelatin_box",
        "--ycb-dir",
        ycb.to_str().unwrap(),
        "--proposer",
        "analytic",
        "--model",
        "no-such-model-folder",
        "--grasps",
        "2",
    ]);
    assert!(stdout.contains("by source: analytic: "), "{stdout}");
    assert_eq!(j["grasps"], 2);
    assert_eq!(j["sources"]["analytic"]["samples"], j["samples"]);
    assert_eq!(j["sources"]["analytic"]["certified"], j["certified"]);
    assert!(j["sources"].get("cvae").is_none());
    for g in j["per_grasp"].as_array().unwrap() {
        assert_eq!(g["source"], "analytic");
    }
}

#[test]
fn infer_proposer_cvae_uses_the_model_alone() {
    let (stdout, j) = infer_with_report(&[
        "--object",
        "005_tomato_soup_can",
        "--proposer",
        "cvae",
        "--grasps",
        "1",
        "--seed",
        "3",
    ]);
    assert!(!stdout.contains("analytic"), "{stdout}");
    let sources: Vec<&String> = j["sources"].as_object().unwrap().keys().collect();
    assert_eq!(sources, ["cvae"]);
    assert_eq!(j["sources"]["cvae"]["samples"], j["samples"]);
    assert_eq!(
        j["sources"]["cvae"]["drawn"], j["samples"],
        "no screen under cvae"
    );
    assert!(!stdout.contains("CVAE screen"), "{stdout}");
    assert_eq!(j["per_grasp"][0]["source"], "cvae");
}

#[test]
fn the_reach_screen_keeps_the_best_placements_of_each_draw_margins_holding_first() {
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    let make = |screen: usize| {
        let config = AnalyticConfig {
            screen,
            ..AnalyticConfig::default()
        };
        AnalyticProposer::new(&scene, &points, &normals, &Default::default(), &config, 0).unwrap()
    };
    // Without the screen the same proposer hands out the full draw, in order.
    let draw = make(1).propose(32, 0).unwrap();
    let mut screened = make(4);
    let kept = screened.propose(8, 0).unwrap();
    assert_eq!(kept.len(), 8);
    assert_eq!(screened.screened(), 32);
    let refine = dexgrasp::optimisation::RefineConfig::default();
    let score = |p: &[Point3; 3]| {
        let projected = dexgrasp::optimisation::project_placement(&scene, p).unwrap();
        dexgrasp::optimisation::reach(&scene, &projected, &refine)
            .unwrap()
            .score()
    };
    let scores: Vec<Real> = draw.iter().map(score).collect();
    let holds: Vec<bool> = draw
        .iter()
        .map(|p| screened.chain().margin_holds(&scene, p))
        .collect();
    let short = holds.iter().filter(|h| !**h).count();
    assert!(short > 0 && short < 24, "{short} of 32 fall short");
    // The kept placements are the draw's eight best by (margin falls short, reach score),
    // in draw order.
    let mut order: Vec<usize> = (0..draw.len()).collect();
    order.sort_by(|&a, &b| {
        (!holds[a])
            .cmp(&!holds[b])
            .then(scores[a].total_cmp(&scores[b]))
            .then(a.cmp(&b))
    });
    let mut best: Vec<usize> = order[..8].to_vec();
    best.sort_unstable();
    let expected: Vec<[Point3; 3]> = best.iter().map(|&k| draw[k]).collect();
    assert_eq!(kept, expected);
}

/// The soup can standing upright: the rest pose that puts its top highest.
fn standing_can() -> (Object, dexgrasp::math::Iso3) {
    let can = Object::from_catalogue("005_tomato_soup_can", Some(&common::ycb_dir())).unwrap();
    let poses = stable_rest_poses(&can.mesh, &can.com, &Default::default()).unwrap();
    let top = |p: &dexgrasp::math::Iso3| can.mesh.transformed(p).aabb().unwrap().1.z;
    let pose = poses
        .iter()
        .map(|p| p.body_to_world)
        .max_by(|a, b| top(a).total_cmp(&top(b)))
        .unwrap();
    (can, pose)
}

/// A fixed list of placements, `factor × count` of them asked for at a time.
struct Fixed(Vec<[Point3; 3]>);

impl PlacementProposer for Fixed {
    fn propose(&mut self, count: usize, _seed: u64) -> dexgrasp::Result<Vec<[Point3; 3]>> {
        Ok(self.0.iter().cycle().take(count).copied().collect())
    }
}

#[test]
fn the_placement_screen_passes_a_side_grasp_and_ranks_rim_top_and_nan_placements_after_it() {
    use dexgrasp::pipeline::proposers::{screen_order, Chain, PlacementScreen, ScreenedProposer};
    let hand = HandModel::allegro_right();
    let (can, pose) = standing_can();
    let scene = Scene::new(&hand, &can, pose);
    let (lo, hi) = can.mesh.transformed(&pose).aabb().unwrap();
    let c = Point3::from((lo.coords + hi.coords) / 2.0);
    let r = (hi.x - lo.x) / 2.0;
    assert!(
        r > 0.03 && r < 0.036 && hi.z > 0.09,
        "the can stands: r {r}, top {}",
        hi.z
    );
    let side = |deg: Real| {
        let t = deg.to_radians();
        Point3::new(c.x + r * t.cos(), c.y + r * t.sin(), c.z)
    };
    // Thumb opposite the two fingers on the side at mid height: every stage passes.
    let good = [side(0.0), side(150.0), side(210.0)];
    // All three on the lid: the friction cones point the same way (stage 2).
    let lid = |dx: Real, dy: Real| Point3::new(c.x + dx, c.y + dy, hi.z);
    let top = [lid(0.012, 0.0), lid(-0.008, 0.009), lid(-0.008, -0.009)];
    // The thumb on the lid's rim: its patch straddles lid and side (an unstable normal).
    let rim = [Point3::new(c.x + r, c.y, hi.z), side(150.0), side(210.0)];
    let nan = [Point3::new(Real::NAN, 0.0, 0.0); 3];
    let chain = Chain::new(
        &scene,
        &CertifyOptions::default(),
        &AnalyticConfig::default(),
        0,
    );
    let screen = PlacementScreen::new(&scene, chain.clone());
    let ranks = screen.ranks(&[top, good, rim, nan]).unwrap();
    assert_eq!(ranks[1].tier, 0, "closing, thumb opposing: {:?}", ranks[1]);
    assert!(ranks[1].j <= chain.qps.certificate_j);
    for k in [0, 2, 3] {
        assert!(!ranks[k].passed(), "{k}: {:?}", ranks[k]);
    }
    assert!(
        ranks[0].j > chain.qps.certificate_j,
        "the lid alone cannot hold the can"
    );
    assert!(ranks[0].j.is_finite() && ranks[3].j.is_infinite());
    // The passing draw first, then the failures by J, the unprojectable last.
    let order = screen_order(&ranks, 4);
    assert_eq!(order[0], 1);
    assert_eq!(order[3], 3);
    let (a, b) = (order[1], order[2]);
    assert!(ranks[a].j <= ranks[b].j, "{order:?} {ranks:?}");
    assert_eq!(screen_order(&ranks, 2).len(), 2);
    // As a proposer: two draws per placement, the best kept, every draw counted.
    let mut inner = Fixed(vec![top, good, rim, nan]);
    let mut screened = ScreenedProposer::new(&mut inner, screen, 2);
    let kept = screened.propose(2, 0).unwrap();
    assert_eq!(kept.len(), 2);
    assert_eq!(kept[0], good);
    assert_eq!(screened.drawn(), Some(4));
    assert_eq!(screened.passed(), 1);
}

#[test]
fn infer_mixed_screens_the_cvae_and_reports_its_draws() {
    let base = [
        "--object",
        "005_tomato_soup_can",
        "--grasps",
        "2",
        "--seed",
        "1",
    ];
    let (stdout, j) = infer_with_report(&base);
    assert!(
        stdout.contains("CVAE screen: the best of 4 draws"),
        "{stdout}"
    );
    let cvae = &j["sources"]["cvae"];
    let (samples, drawn) = (
        cvae["samples"].as_u64().unwrap(),
        cvae["drawn"].as_u64().unwrap(),
    );
    // Each batch asks for a whole number of placements, four draws each.
    assert!(
        samples >= 2 && drawn >= 4 * samples && drawn % 4 == 0,
        "{cvae}"
    );
    let unscreened = [&base[..], &["--cvae-screen", "1"]].concat();
    let (_, j1) = infer_with_report(&unscreened);
    assert_eq!(
        j1["sources"]["cvae"]["drawn"],
        j1["sources"]["cvae"]["samples"]
    );
    // What two equal runs share: every count and each grasp's record, less its wall time.
    let run = |j: &serde_json::Value| {
        let mut v = serde_json::json!({});
        for key in ["samples", "certified", "rejections", "sources", "per_grasp"] {
            v[key] = j[key].clone();
        }
        for g in v["per_grasp"].as_array_mut().into_iter().flatten() {
            g.as_object_mut().map(|o| o.remove("seconds"));
        }
        v
    };
    // The default draws z from the shipped model's kept posteriors: the same run as naming
    // them, and another than N(0, I).
    let prior = |p: &'static str| [&unscreened[..], &["--latent-prior", p]].concat();
    let (_, jp) = infer_with_report(&prior("posteriors"));
    assert_eq!(run(&jp), run(&j1));
    let (_, js) = infer_with_report(&prior("standard"));
    assert_ne!(run(&js), run(&j1));
    // A model whose config.json holds no `latent_prior` draws N(0, I) under every choice:
    // the same samples, rejections and grasps.
    let dir = tempfile::tempdir().unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/model");
    std::fs::copy(shipped.join("weights.bpk"), dir.path().join("weights.bpk")).unwrap();
    let mut config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(shipped.join("config.json")).unwrap())
            .unwrap();
    assert!(config
        .as_object_mut()
        .unwrap()
        .remove("latent_prior")
        .is_some());
    std::fs::write(dir.path().join("config.json"), config.to_string()).unwrap();
    let bare =
        |p: &'static str| [&prior(p)[..], &["--model", dir.path().to_str().unwrap()]].concat();
    let (_, bs) = infer_with_report(&bare("standard"));
    assert_eq!(run(&bs), run(&js));
    for p in ["fitted", "posteriors"] {
        let (_, b) = infer_with_report(&bare(p));
        assert_eq!(run(&b), run(&bs), "{p}");
    }
}

#[test]
fn the_analytic_pair_distance_relaxes_on_a_small_cone_only() {
    use dexgrasp::pipeline::proposers::MIN_SURVIVORS;
    let hand = HandModel::allegro_right();
    let (cone, pose) = lying_cone();
    let scene = Scene::new(&hand, &cone, pose);
    let mut a = common::default_analytic(&scene);
    let d = a.chain().prune.min_pair_distance;
    assert!((0.012..0.03).contains(&d), "relaxed to {d}");
    assert_eq!(
        a.survivors(),
        None,
        "at least {MIN_SURVIVORS}, not yet enumerated"
    );
    a.enumerate();
    let survivors = a.survivors().unwrap();
    assert!(survivors >= MIN_SURVIVORS, "{survivors} triples");
    // At the dataset's 3 cm no triple passes; the relaxed chain proposes, and some certify.
    let strict = dexgrasp::dataset::triples::PruneConfig {
        min_pair_distance: 0.03,
        ..a.chain().prune
    };
    let (none, _) =
        dexgrasp::dataset::triples::enumerate_triples(a.candidates(), &a.chain().span, &strict);
    assert!(none.is_empty(), "{} triples at 3 cm", none.len());
    let placements = a.propose(8, 0).unwrap();
    assert!(!placements.is_empty());
    let sugar = sugar_box();
    let rest = &stable_rest_poses(&sugar.mesh, &sugar.com, &Default::default()).unwrap()[0];
    let box_scene = Scene::new(&hand, &sugar, rest.body_to_world);
    assert_eq!(
        common::default_analytic(&box_scene)
            .chain()
            .prune
            .min_pair_distance,
        0.03
    );
    two_analytic_grasps_certify(&scene, &mut a);
}

#[test]
fn the_analytic_candidates_go_down_the_sides_of_a_lying_plate_when_no_triple_passes() {
    use dexgrasp::dataset::candidates::keep_candidates;
    use dexgrasp::dataset::triples::enumerate_triples;
    use dexgrasp::pipeline::proposers::{lowest_contact_height, AnalyticConfig};
    let hand = HandModel::allegro_right();
    // A plate 2 × 10 × 15 cm lying flat: its sides reach 2 cm up, and a tip of r = 12 mm
    // touching them is centred at most 8 mm below the top edge.
    let mesh = dexgrasp::geometry::primitives::box_mesh("plate", [0.01, 0.05, 0.075]);
    let plate = Object::from_mesh("plate", mesh, dexgrasp::math::Iso3::identity(), 0.3);
    let rest = &stable_rest_poses(&plate.mesh, &plate.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &plate, rest.body_to_world);
    let mut a = common::default_analytic(&scene);
    let floor = lowest_contact_height(&scene, &Default::default());
    let margin = AnalyticConfig::default().table_margin;
    assert!(
        (floor - 0.013).abs() < 1e-12 && floor < margin,
        "{floor} {margin}"
    );
    let low: Vec<usize> = (0..a.candidates().len())
        .filter(|&i| a.candidates().points[i].z < margin)
        .collect();
    assert!(!low.is_empty(), "no candidate below {margin} m");
    assert!(a.candidates().points.iter().all(|p| p.z >= floor));
    // Without those candidates no triple passes stages 1-3: only the top face is left.
    let (high, _) = keep_candidates(a.candidates(), |p, n| (p.z >= margin).then_some(*n));
    let (none, _) = enumerate_triples(&high, &a.chain().span, &a.chain().prune);
    assert!(none.is_empty(), "{} triples above {margin} m", none.len());
    a.enumerate();
    assert!(a.survivors().unwrap() > 0);
    two_analytic_grasps_certify(&scene, &mut a);
}

/// An analytic run of `a` for two grasps (30 s budget) gets both, and its report holds.
fn two_analytic_grasps_certify(
    scene: &Scene,
    a: &mut dexgrasp::pipeline::proposers::AnalyticProposer,
) {
    let config = PlanConfig {
        grasps: 2,
        budget_seconds: 30.0,
        ..PlanConfig::default()
    };
    let report = common::analytic_run(scene, a, &config);
    assert_eq!(report.grasps.len(), 2, "{:?}", report.rejections);
    check_report(scene, &report);
}

/// procedural_0242 under seed 0 in its likeliest rest pose: a cone 3.2 cm across and 4.4 cm
/// long, lying on its side.
fn lying_cone() -> (Object, dexgrasp::math::Iso3) {
    let cone = dexgrasp::geometry::procedural::procedural_shape(0, 242).to_object();
    let pose = likeliest_pose(&cone);
    (cone, pose)
}

/// The body-to-world pose of `object`'s most probable rest pose on the table.
fn likeliest_pose(object: &Object) -> dexgrasp::math::Iso3 {
    stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0].body_to_world
}

#[test]
fn the_analytic_proposer_starts_no_wrench_qp_past_the_run_deadline_and_loses_nothing() {
    let hand = HandModel::allegro_right();
    let (cone, pose) = lying_cone();
    let scene = Scene::new(&hand, &cone, pose);
    let mut late = common::default_analytic(&scene);
    let now = std::time::Instant::now();
    late.set_deadline(now);
    assert!(late.propose(16, 0).unwrap().is_empty());
    // Nor did the candidates double for want of passing triples.
    let mut fresh = common::default_analytic(&scene);
    assert_eq!(late.candidates().points, fresh.candidates().points);
    // A later deadline: the proposer goes on where it stood, as if never stopped.
    late.set_deadline(now + std::time::Duration::from_secs(3600));
    for seed in 0..3 {
        let (a, b) = (
            late.propose(16, seed).unwrap(),
            fresh.propose(16, seed).unwrap(),
        );
        assert!(!a.is_empty());
        assert_eq!(a, b, "batch {seed}");
    }
}

#[test]
fn a_budget_no_clock_reaches_leaves_the_sample_cap_to_end_the_run() {
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    for budget in [Real::NAN, Real::INFINITY, 1e30] {
        let mut hopeless = common::Hopeless(0);
        let proposers = Proposers {
            primary: TaggedProposer {
                source: ProposalSource::Cvae,
                proposer: &mut hopeless,
            },
            fallback: None,
        };
        let config = PlanConfig {
            budget_seconds: budget,
            max_samples: 20,
            ..PlanConfig::default()
        };
        let report = plan_sources(&scene, proposers, &config, |_, _| {}).unwrap();
        assert_eq!(report.z_samples, 20, "budget {budget}");
        assert!(report.grasps.is_empty());
    }
}

#[test]
fn the_analytic_proposer_doubles_its_candidates_when_its_triples_run_out() {
    let hand = HandModel::allegro_right();
    let (cone, pose) = lying_cone();
    let scene = Scene::new(&hand, &cone, pose);
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    let make = |max_points: usize| {
        let config = AnalyticConfig {
            max_points,
            ..AnalyticConfig::default()
        };
        AnalyticProposer::new(&scene, &points, &normals, &Default::default(), &config, 0).unwrap()
    };
    let drain = |p: &mut AnalyticProposer| {
        let mut all = Vec::new();
        loop {
            let batch = p.propose(16, 0).unwrap();
            if batch.is_empty() || all.len() > 400 {
                return all;
            }
            all.extend(batch);
        }
    };
    // Without more points the chain runs out after a few dozen placements.
    let mut fixed = make(256);
    let few = drain(&mut fixed);
    assert!(!few.is_empty() && few.len() < 100, "{}", few.len());
    let mut growing = make(1024);
    let first = growing.candidates().clone();
    let many = drain(&mut growing);
    assert!(
        many.len() > 2 * few.len(),
        "{} against {}",
        many.len(),
        few.len()
    );
    // The first candidates are kept, in order, and more join; no placement comes twice.
    let now = growing.candidates();
    assert!(now.len() > first.len());
    assert_eq!(now.points[..first.len()], first.points[..]);
    let key = |p: &[Point3; 3]| p.map(|x| [x.x, x.y, x.z].map(Real::to_bits));
    let mut keys: Vec<_> = many.iter().map(key).collect();
    keys.sort_unstable();
    keys.dedup();
    assert_eq!(keys.len(), many.len());
    // Until the first triples run short, both propose the same.
    assert_eq!(many[..16], few[..16]);
}

#[test]
fn a_run_that_keeps_finding_the_same_grasps_stops_and_fills_up() {
    let hand = HandModel::allegro_right();
    let (cone, pose) = lying_cone();
    let scene = Scene::new(&hand, &cone, pose);
    let config = PlanConfig {
        grasps: 10,
        max_duplicate_run: 12,
        budget_seconds: 120.0,
        ..PlanConfig::default()
    };
    let report = common::analytic_run(&scene, &mut common::default_analytic(&scene), &config);
    assert!(report.saturated && report.budget_exhausted);
    assert_eq!(report.to_json()["saturated"], true);
    assert_eq!(report.grasps.len(), 10);
    let distinct = report.grasps.iter().filter(|g| !g.spare).count();
    assert!((1..10).contains(&distinct), "{distinct} distinct");
    // The spares follow the distinct grasps and each lies within 1 cm of one of them.
    for (k, g) in report.grasps.iter().enumerate() {
        assert_eq!(g.spare, k >= distinct);
    }
    let contacts = |g: &dexgrasp::pipeline::plan_grasps::PlannedGrasp| -> Vec<Point3> {
        g.record
            .contacts
            .iter()
            .map(|c| Point3::from(c.point))
            .collect()
    };
    for s in &report.grasps[distinct..] {
        let near = report.grasps[..distinct].iter().any(|g| {
            dexgrasp::grasp::diversity::placement_distance(&contacts(g), &contacts(s))
                <= config.min_separation
        });
        assert!(near);
    }
    // The last 12 certified samples were all near duplicates.
    assert!(report.rejections.duplicate >= 12);
    assert!(report.z_samples < config.max_samples);
    check_report(&scene, &report);
}

/// A primary that has nothing to propose.
struct Dry;

impl PlacementProposer for Dry {
    fn propose(&mut self, _count: usize, _seed: u64) -> dexgrasp::Result<Vec<[Point3; 3]>> {
        Ok(Vec::new())
    }
}

#[test]
fn a_primary_that_runs_dry_leaves_the_batch_to_the_fallback() {
    let hand = HandModel::allegro_right();
    let object = sugar_box();
    let rest = &stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap()[0];
    let scene = Scene::new(&hand, &object, rest.body_to_world);
    let mut dry = Dry;
    let mut fallback = common::default_analytic(&scene);
    let proposers = Proposers {
        primary: TaggedProposer {
            source: ProposalSource::Cvae,
            proposer: &mut dry,
        },
        fallback: Some((
            TaggedProposer {
                source: ProposalSource::Analytic,
                proposer: &mut fallback,
            },
            MixPolicy::default(),
        )),
    };
    let config = PlanConfig {
        grasps: 2,
        ..PlanConfig::default()
    };
    let report = plan_sources(&scene, proposers, &config, |_, _| {}).unwrap();
    assert_eq!(report.grasps.len(), 2, "{:?}", report.rejections);
    assert_eq!(report.sources[0].samples, 0);
    assert_eq!(report.sources[1].samples, report.z_samples);
    assert!(report
        .grasps
        .iter()
        .all(|g| g.source == ProposalSource::Analytic));
    check_report(&scene, &report);
}

#[test]
fn the_analytic_candidates_leave_out_the_lid_just_inside_the_rim_of_the_real_can() {
    use dexgrasp::dataset::candidates::stable_candidates;
    let hand = HandModel::allegro_right();
    let (can, pose) = standing_can();
    let scene = Scene::new(&hand, &can, pose);
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    let config = AnalyticConfig::default();
    let a =
        AnalyticProposer::new(&scene, &points, &normals, &Default::default(), &config, 0).unwrap();
    let picked = common::proposer_farthest_points(&points, &normals, &config, 0);
    let chain = a.chain();
    let (stable, _) = stable_candidates(&picked, &can.sdf, &pose, &chain.patch, 0.0);
    let kept = a.candidates();
    let dropped: Vec<&Point3> = stable
        .points
        .iter()
        .filter(|p| !kept.points.contains(p))
        .collect();
    assert_eq!(kept.len() + dropped.len(), stable.len());
    assert!(kept.points.iter().all(|p| chain.tip_fits(&scene, p)));
    assert!(dropped.iter().all(|p| !chain.tip_fits(&scene, p)));
    let top = can.mesh.transformed(&pose).aabb().unwrap().1.z;
    // The lid lies a few millimetres below the rim's top (one of 217 on this cloud).
    assert!(!dropped.is_empty());
    for p in &dropped {
        assert!(top - p.z > 0.001 && top - p.z < 0.008, "{p:?}, top {top}");
    }
}

/// A 9 cm regular tetrahedron and its most probable rest pose, on a face.
fn resting_tetrahedron() -> (Object, dexgrasp::math::Iso3) {
    use dexgrasp::geometry::primitives::regular_tetrahedron;
    let mesh = regular_tetrahedron("tetrahedron", 0.09);
    let volume = mesh.volume();
    let object = Object::from_mesh(
        "tetrahedron",
        mesh,
        dexgrasp::math::Iso3::identity(),
        500.0 * volume,
    );
    let pose = likeliest_pose(&object);
    (object, pose)
}

#[test]
fn below_the_tetrahedrons_friction_floor_nothing_is_proposed_and_above_it_placements_are() {
    use dexgrasp::pipeline::proposers::{PlacementScreen, ScreenedProposer};
    let hand = HandModel::allegro_right();
    // (μ, whether the chain may propose): balance from 1/(2√2) ≈ 0.354, the 0.01 margin
    // from 0.364.
    let (object, pose) = resting_tetrahedron();
    let scene = Scene::new(&hand, &object, pose);
    let (points, normals) = observed_cloud(&scene, 2048, 0).unwrap();
    for (mu, admits) in [(0.3, false), (0.36, false), (0.4, true)] {
        let cert = CertifyOptions {
            friction: mu,
            ..CertifyOptions::default()
        };
        let config = AnalyticConfig::default();
        let mut analytic =
            AnalyticProposer::new(&scene, &points, &normals, &cert, &config, 0).unwrap();
        let floor = analytic.chain().friction_floor.expect("a floor on a cloud");
        assert!((floor.mu - 0.3536).abs() < 2e-3, "{floor:?}");
        assert!(
            (floor.least_friction(0.01) - 0.364).abs() < 2e-3,
            "{floor:?}"
        );
        assert_eq!(analytic.chain().admits_balance(), admits, "μ {mu}");
        let mut hopeless = common::Hopeless(0);
        let chain = analytic.chain().clone();
        let mut screened =
            ScreenedProposer::new(&mut hopeless, PlacementScreen::new(&scene, chain), 4);
        let drawn = screened.propose(8, 0).unwrap();
        assert_eq!(drawn.is_empty(), !admits, "μ {mu}: the screen");
        assert_eq!(
            hopeless.0,
            if admits { 32 } else { 0 },
            "μ {mu}: draws asked"
        );
        let placements = analytic.propose(8, 0).unwrap();
        assert_eq!(placements.is_empty(), !admits, "μ {mu}: the chain");
    }
}

#[test]
fn no_real_scan_has_a_friction_floor_at_the_default_friction() {
    let hand = HandModel::allegro_right();
    for entry in dexgrasp::geometry::catalogue::catalogue() {
        let object = Object::from_catalogue(entry.name, Some(&common::ycb_dir())).unwrap();
        let scene = Scene::new(&hand, &object, likeliest_pose(&object));
        let analytic = common::default_analytic(&scene);
        let floor = analytic.chain().friction_floor.expect("a floor on a cloud");
        // Opposite sides face each other: the forces balance without friction.
        assert!(floor.mu < 1e-3, "{}: {floor:?}", entry.name);
        assert!(analytic.chain().admits_balance(), "{}", entry.name);
    }
}

#[test]
fn infer_names_the_friction_a_tetrahedron_needs_and_plans_nothing_below_it() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("tetrahedron.obj");
    dexgrasp::geometry::mesh_io::save_obj(
        &dexgrasp::geometry::primitives::regular_tetrahedron("tetrahedron", 0.09),
        &mesh,
    )
    .unwrap();
    let (stdout, j) = infer_exiting_with(
        i32::from(dexgrasp::cli::EXIT_NO_GRASP),
        &["--mesh", mesh.to_str().unwrap(), "--friction", "0.3"],
    );
    assert!(
        stdout.contains("no grasp at μ = 0.3 with --min-margin 0.01")
            && stdout.contains("cancel only from μ = 0.354")
            && stdout.contains("along every axis only from μ = 0.364"),
        "{stdout}"
    );
    assert!(stdout.contains("a grasp needs μ ≥ 0.364"), "{stdout}");
    assert_eq!(j["samples"], 0);
    assert_eq!(j["grasps"], 0);
}

#[test]
fn the_friction_floor_counts_only_points_a_tip_could_touch_above_the_table() {
    use dexgrasp::geometry::primitives::box_mesh;
    use dexgrasp::math::Vec3;
    use dexgrasp::pipeline::proposers::reachable_friction_floor;
    let hand = HandModel::allegro_right();
    let cube = Object::from_mesh(
        "cube",
        box_mesh("cube", [0.03; 3]),
        dexgrasp::math::Iso3::identity(),
        0.1,
    );
    let scene = Scene::new(
        &hand,
        &cube,
        dexgrasp::math::Iso3::translation(0.0, 0.0, 0.03),
    );
    // (height, outward normal): the top and a wall high up count; the face on the table and
    // a wall 5 mm up (a 12 mm tip centred 7–11 mm out would be in the table) do not.
    let at = |pts: &[(Real, Vec3)]| {
        let points: Vec<Point3> = pts.iter().map(|(h, _)| Point3::new(0.0, 0.0, *h)).collect();
        let normals: Vec<Vec3> = pts.iter().map(|(_, n)| *n).collect();
        reachable_friction_floor(&scene, &points, &normals).unwrap()
    };
    let low = [
        (0.06, Vec3::z()),
        (0.03, Vec3::x()),
        (0.0, -Vec3::z()),
        (0.005, -Vec3::x()),
    ];
    // Inward normals −z and −x: within 45° of (−1, 0, −1)/√2, so μ* = tan 45°.
    let f = at(&low);
    assert!((f.mu - 1.0).abs() < 1e-4, "{f:?}");
    // The same wall 2 cm up faces the first one: the forces balance without friction.
    let mut high = low;
    high[3].0 = 0.02;
    assert!(at(&high).mu < 1e-4);
    // A downward-sloping face is reached from below only with room for the tip under it.
    let slope = Vec3::new(-1.0, 0.0, -1.0).normalize();
    let mut under = low;
    under[3] = (0.012, slope);
    assert!((at(&under).mu - 1.0).abs() < 1e-4);
    under[3] = (0.03, slope);
    assert!(at(&under).mu < 1e-4);
}
