//! `infer` end to end with the shipped CVAE: latency per certified grasp, certified grasps per
//! z sample and diversity, on the six YCB objects (seen in training) and on shapes the model
//! never saw.
//!
//! `cargo bench --bench infer [-- WORD]` runs, per object in its most probable rest pose, the
//! observed cloud → proposals → projection, IK, bilevel step → certify loop of
//! `pipeline::plan_grasps` until N = 10 distinct certified grasps, on rayon's threads, and
//! prints the wall time of the loop, the median and p90 time per certified grasp (the
//! refinement time of its samples since the previous accepted grasp, rejected ones included;
//! the scene setup is reported separately), certified grasps per z sample, and H_mean with
//! the placement-cluster count. The YCB objects are the real scans
//! when `../shared/assets` (or `$DEXGRASP_ASSETS`) is there, else the built-in shapes.
//!
//! The unseen shapes are four built here and seven procedural shapes the big set never holds:
//! `procedural_0240` … `procedural_0246` under seed 0, one of each kind (the set's recipe,
//! `procedural:240`, takes indices 0 … 239). The last lines give each group's certified grasps
//! per sample, per proposer, over all its samples.
//!
//! Each object runs three times: `cvae` (the paper's pipeline, the row above), `mixed`
//! (`infer`'s default: the CVAE screened by the analytic chain, the best of 4 draws per
//! placement, and analytic placements joining when it certifies little; certified per sample
//! per source, and the CVAE's draws) and `analytic` alone (the dataset's pruning chain on the observed
//! cloud; its set-up is the proposer's construction).
//!
//! The model is the shipped one in `data/model`, or the folder `$DEXGRASP_MODEL` names (a
//! `train --out` folder), to compare a new model with it; `$DEXGRASP_LATENT_PRIOR` picks where
//! its z are drawn from, as `infer --latent-prior` (`posteriors`, the default, `fitted` or
//! `standard`).
//!
//! `BENCH_SEEDS=N` runs every row under seeds 0 … N − 1 (the latent samples, the observed
//! cloud's sampling and the analytic proposer, as `infer --seed`) and pools the group lines
//! over them: one seed's counts are one draw, and a change within a few samples of them is
//! noise. The default, 1, runs seed 0 alone.
//!
//! With the real scans, rows `view NAME` follow: each scan in its most probable rest pose
//! seen by one camera drawn from gen_dataset's view distribution (seed = the object's index),
//! planned on that single view (`Object::from_view`: the hand kept out of the hidden space,
//! contacts on the observed points), with a 20 s budget per run. Rows `depth view NAME` plan
//! on the same points without the renderer's normals, estimated as for a depth camera's
//! cloud (`infer --cloud` with `x y z` alone).

use dexgrasp::geometry::camera::{render_object, sample_cameras, ViewConfig};
use dexgrasp::geometry::catalogue::catalogue;
use dexgrasp::geometry::cloud::shadow::ShadowConfig;
use dexgrasp::geometry::cloud::{CloudSurfaceConfig, PointCloud};
use dexgrasp::geometry::mesh::Mesh;
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::primitives::{box_mesh, regular_tetrahedron, revolve, sphere_mesh};
use dexgrasp::geometry::procedural::procedural_shape;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Iso3, Point3, Real, Vec3};
use dexgrasp::model::Proposer;
use dexgrasp::optimisation::RefineConfig;
use dexgrasp::pipeline::infer::LatentPriorChoice;
use dexgrasp::pipeline::plan_grasps::{
    diversity, observed_cloud, plan_sources, CvaeProposer, PlacementProposer, PlanConfig,
    PlanReport, Proposers, TaggedProposer,
};
use dexgrasp::pipeline::proposers::{
    AnalyticConfig, AnalyticProposer, PlacementScreen, ProposalSource, ProposerChoice,
    ScreenedProposer,
};
use std::path::PathBuf;
use std::time::Instant;

fn ycb_dir() -> Option<PathBuf> {
    let assets = std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/assets")));
    let dir = assets.join("ycb/meshes");
    dir.is_dir().then_some(dir)
}

fn unseen() -> Vec<Object> {
    let density = 500.0;
    let mk = |name: &str, mesh: Mesh| {
        let volume = mesh.volume();
        Object::from_mesh(name, mesh, Iso3::identity(), density * volume)
    };
    let bottle: Vec<(Real, Real)> = vec![
        (0.0, 0.0),
        (0.022, 0.0),
        (0.022, 0.14),
        (0.012, 0.17),
        (0.012, 0.2),
        (0.0, 0.2),
    ];
    let mut objects = vec![
        mk(
            "tetrahedron",
            regular_tetrahedron("tetrahedron, 9 cm edge", 0.09),
        ),
        mk("sphere", sphere_mesh("sphere, r 4 cm", 0.04, 24)),
        mk(
            "thin_bottle",
            revolve("thin bottle, r 2.2 cm, 20 cm", &bottle, 24),
        ),
        mk(
            "flat_case",
            box_mesh("flat case 16 x 10 x 3 cm", [0.08, 0.05, 0.015]),
        ),
    ];
    // The big set's recipe draws procedural:240 under seed 0, so 240 onwards are new shapes.
    objects.extend((240..247).map(|k| procedural_shape(0, k).to_object()));
    objects
}

fn percentile(v: &mut [Real], p: Real) -> Real {
    v.sort_by(Real::total_cmp);
    if v.is_empty() {
        return Real::NAN;
    }
    v[((v.len() as Real - 1.0) * p).round() as usize]
}

fn choice_name(choice: ProposerChoice) -> &'static str {
    match choice {
        ProposerChoice::Cvae => "cvae",
        ProposerChoice::Mixed => "mixed",
        ProposerChoice::Analytic => "analytic",
    }
}

/// One line per (object, proposer): grasps, samples, certified per sample (per source for
/// `mixed`), time per grasp and diversity.
fn print_row(
    scene: &Scene,
    label: &str,
    choice: ProposerChoice,
    report: &PlanReport,
    setup: Real,
    built: Real,
    wall: Real,
) {
    let mut t: Vec<Real> = report.grasps.iter().map(|g| 1e3 * g.seconds).collect();
    let d = if report.grasps.is_empty() {
        None
    } else {
        Some(diversity(scene, &report.grasps).unwrap())
    };
    let per = |samples: usize, certified: usize| certified as Real / samples.max(1) as Real;
    let sources: Vec<String> = report
        .sources
        .iter()
        .map(|c| {
            format!(
                "{} {:.3} of {}{}",
                c.source.name(),
                per(c.samples, c.certified),
                c.samples,
                if c.drawn != c.samples {
                    format!(", {} drawn", c.drawn)
                } else {
                    String::new()
                }
            )
        })
        .collect();
    let name = choice_name(choice);
    let setup = match choice {
        ProposerChoice::Cvae => format!("scene setup {:.0} ms", 1e3 * setup),
        _ => format!("proposer setup {:.0} ms", 1e3 * built),
    };
    println!(
        "infer {label} [{name}]: {} grasps, {} z samples, certified per z sample {:.3} ({}); {:.2} s wall; ms per certified grasp median {:.1} p90 {:.1}; H_mean {:.3} nats, {} clusters; {setup}",
        report.grasps.len(),
        report.z_samples,
        per(report.z_samples, report.certified),
        sources.join(", "),
        wall,
        percentile(&mut t, 0.5),
        percentile(&mut t, 0.9),
        d.map_or(Real::NAN, |d| d.h_mean),
        d.map_or(0, |d| d.clusters),
    );
}

/// (group, proposer) → (samples, certified), summed over the group's objects.
type Totals = std::collections::BTreeMap<(&'static str, &'static str), (usize, usize)>;

/// The three proposers' rows on one scene; returns the CVAE's times per grasp, ms.
fn rows(
    scene: &Scene,
    label: &str,
    model: &Proposer,
    config: &PlanConfig,
    setup: Real,
    totals: &mut Totals,
) -> Vec<Real> {
    // Sampled again outside the timed set-up: deterministic, so the same cloud (under the
    // run's seed, as `infer` samples it).
    let (points, normals) = observed_cloud(scene, 2048, config.seed).unwrap();
    let mut times = Vec::new();
    for choice in [
        ProposerChoice::Cvae,
        ProposerChoice::Mixed,
        ProposerChoice::Analytic,
    ] {
        // As `infer` sets it for this choice.
        let config = &PlanConfig {
            refine: RefineConfig {
                ik_abandon_distance: choice.ik_abandon_distance(),
                ..config.refine
            },
            ..config.clone()
        };
        let built = Instant::now();
        let mut analytic = (choice != ProposerChoice::Cvae).then(|| {
            AnalyticProposer::new(
                scene,
                &points,
                &normals,
                &config.refine.certificate,
                &AnalyticConfig::default(),
                config.seed,
            )
            .unwrap()
        });
        let built = built.elapsed().as_secs_f64();
        let mut cvae = CvaeProposer {
            model,
            points: points.clone(),
            normals: normals.clone(),
        };
        // As `infer`: under `mixed` the CVAE proposes the best of its draws by the screen.
        let mut screened = None;
        let cvae: &mut dyn PlacementProposer = match (choice, analytic.as_ref()) {
            (ProposerChoice::Mixed, Some(a)) => screened.insert(ScreenedProposer::new(
                &mut cvae,
                PlacementScreen::new(scene, a.chain().clone()),
                choice.default_cvae_screen(),
            )),
            _ => &mut cvae,
        };
        let tag = |source, proposer| TaggedProposer { source, proposer };
        let proposers = match (choice, analytic.as_mut()) {
            (ProposerChoice::Analytic, Some(a)) => Proposers {
                primary: tag(ProposalSource::Analytic, a),
                fallback: None,
            },
            (ProposerChoice::Mixed, Some(a)) => Proposers::mixed(scene, cvae, a),
            _ => Proposers {
                primary: tag(ProposalSource::Cvae, cvae),
                fallback: None,
            },
        };
        let run = Instant::now();
        let report = plan_sources(scene, proposers, config, |_, _| {}).unwrap();
        let wall = run.elapsed().as_secs_f64();
        let group = if label.starts_with("seen") {
            "seen YCB"
        } else if label.starts_with("view") {
            "single views"
        } else if label.starts_with("depth view") {
            "single views, depth only"
        } else if label.contains("procedural") {
            "unseen procedural"
        } else {
            "unseen built here"
        };
        let t = totals.entry((group, choice_name(choice))).or_default();
        t.0 += report.z_samples;
        t.1 += report.certified;
        if choice == ProposerChoice::Cvae {
            times.extend(report.grasps.iter().map(|g| 1e3 * g.seconds));
        }
        print_row(scene, label, choice, &report, setup, built, wall);
    }
    times
}

/// Single camera views of the six real scans in their most probable rest pose: one camera
/// each from gen_dataset's view distribution (seed = the object's index), rendered with the
/// default camera (seed 0), planned on the view's shadow volume.
fn views(ycb: &std::path::Path) -> Vec<(String, Object)> {
    catalogue()
        .iter()
        .map(|e| e.name)
        .enumerate()
        .flat_map(|(k, n)| {
            let truth = Object::from_catalogue(n, Some(ycb)).unwrap();
            let pose = stable_rest_poses(&truth.mesh, &truth.com, &Default::default()).unwrap()[0]
                .body_to_world;
            let (lo, hi) = truth.mesh.transformed(&pose).aabb().unwrap();
            let centre = Point3::from((lo.coords + hi.coords) / 2.0);
            let cfg = ViewConfig::default();
            let cam = sample_cameras(&centre, 1, &cfg, k as u64)[0];
            let view = render_object(&truth, &pose, &cam, &cfg.intrinsics, 0).unwrap();
            let eye = Point3::from(cam.translation.vector);
            let plan_on = |normals: Option<Vec<Vec3>>| {
                let cloud = PointCloud::new(format!("view of {n}"), view.points.clone(), normals);
                Object::from_view(
                    n,
                    cloud,
                    Some(eye),
                    None,
                    CloudSurfaceConfig::default(),
                    &ShadowConfig::default(),
                )
                .unwrap()
            };
            [
                (format!("view {n}"), plan_on(Some(view.normals.clone()))),
                (format!("depth view {n}"), plan_on(None)),
            ]
        })
        .collect()
}

fn main() {
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let model_dir = std::env::var_os("DEXGRASP_MODEL").map_or_else(
        || PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/data/model")),
        PathBuf::from,
    );
    let model = Proposer::load(&model_dir)
        .unwrap_or_else(|e| panic!("the model in {}: {e}", model_dir.display()));
    let prior = std::env::var("DEXGRASP_LATENT_PRIOR").unwrap_or_else(|_| "posteriors".into());
    let model = <LatentPriorChoice as clap::ValueEnum>::from_str(&prior, false)
        .unwrap_or_else(|e| {
            panic!("DEXGRASP_LATENT_PRIOR={prior}: {e}; use standard, fitted or posteriors")
        })
        .apply(model);
    println!("model: {} (z from the {prior} prior)", model_dir.display());
    let hand = HandModel::allegro_right();
    let ycb = ycb_dir();
    let mut objects: Vec<(String, Object)> = catalogue()
        .iter()
        .map(|e| e.name)
        .map(|n| {
            let o = Object::from_catalogue(n, ycb.as_deref()).unwrap();
            (format!("seen {n}"), o)
        })
        .collect();
    objects.extend(
        unseen()
            .into_iter()
            .map(|o| (format!("unseen {}", o.name), o)),
    );
    println!(
        "objects: {} (YCB {})",
        objects.len(),
        if ycb.is_some() {
            "real scans"
        } else {
            "built-in shapes"
        }
    );
    let config = PlanConfig {
        grasps: 10,
        budget_seconds: 60.0,
        ..PlanConfig::default()
    };
    // One sample count is one draw of the seed: BENCH_SEEDS=N runs seeds 0 … N − 1 and pools
    // them, so that a change is judged on more than one draw.
    let seeds: u64 = std::env::var("BENCH_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(1);
    let seeded = |label: &str, s: u64| {
        if seeds > 1 {
            format!("{label} seed {s}")
        } else {
            label.to_string()
        }
    };
    let mut all_times = Vec::new();
    let mut totals = Totals::new();
    for (label, object) in &objects {
        if filter.as_ref().is_some_and(|f| !label.contains(f.as_str())) {
            continue;
        }
        let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
        let setup = Instant::now();
        let scene = Scene::new(&hand, object, poses[0].body_to_world);
        let _ = observed_cloud(&scene, 2048, 0).unwrap();
        scene.prepare();
        let setup = setup.elapsed().as_secs_f64();
        for s in 0..seeds {
            let config = PlanConfig {
                seed: s,
                ..config.clone()
            };
            let label = seeded(label, s);
            all_times.extend(rows(&scene, &label, &model, &config, setup, &mut totals));
        }
    }
    // A view that admits no grasp would spend the full minute on each CVAE run.
    let view_config = PlanConfig {
        budget_seconds: 20.0,
        ..config.clone()
    };
    if let Some(dir) = ycb.as_deref() {
        for (label, object) in views(dir) {
            if filter.as_ref().is_some_and(|f| !label.contains(f.as_str())) {
                continue;
            }
            let setup = Instant::now();
            let scene = Scene::new(&hand, &object, Iso3::identity());
            let _ = observed_cloud(&scene, 2048, 0).unwrap();
            scene.prepare();
            let setup = setup.elapsed().as_secs_f64();
            for s in 0..seeds {
                let config = PlanConfig {
                    seed: s,
                    ..view_config.clone()
                };
                rows(
                    &scene,
                    &seeded(&label, s),
                    &model,
                    &config,
                    setup,
                    &mut totals,
                );
            }
        }
    }
    for ((group, name), (samples, certified)) in &totals {
        println!(
            "infer {group} [{name}]: certified per sample {:.3} ({certified} of {samples})",
            *certified as Real / (*samples).max(1) as Real
        );
    }
    println!(
        "infer all [cvae]: ms per certified grasp median {:.1} p90 {:.1} over {} grasps",
        percentile(&mut all_times, 0.5),
        percentile(&mut all_times, 0.9),
        all_times.len()
    );
}
