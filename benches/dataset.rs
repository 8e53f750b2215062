//! gen_dataset throughput: triples per second through each pruning stage, IK attempts and
//! certified grasps per second through the whole pipeline, and peak RSS.
//!
//! `cargo bench --bench dataset` (release). The pruning part: built-in shapes, 256
//! candidates, rest pose 0. The pipeline part runs `gen_dataset::run` on the six real YCB
//! scans (`$DEXGRASP_ASSETS` or `../shared/assets`; most probable rest pose, 16 IK attempts
//! per pose, the default flood of neighbours per certified attempt, 8 camera views, all
//! threads) and prints certified grasps per second (wall) and per CPU-second, the time of
//! each stage and the yield of each.

use dexgrasp::dataset::candidates::{sample_candidates, HandSpan};
use dexgrasp::dataset::triples::{enumerate_triples, select_attempts, PruneConfig, QpStage};
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::{stable_rest_poses, RestPoseConfig};
use dexgrasp::grasp::certify::CertifyConfig;
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::pipeline::gen_dataset::{self, GenConfig, Preset, RunOptions};
use dexgrasp::wrench::WrenchConfig;
use std::time::Instant;

mod common;

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let threads = rayon::current_num_threads();
    println!("rayon threads: {threads}");
    let model = HandModel::allegro_right();
    let prune = PruneConfig::default();
    let span = HandSpan::estimate(&model, 20_000, 0.005, 1);
    for name in [
        "005_tomato_soup_can",
        "006_mustard_bottle",
        "003_cracker_box",
    ] {
        let object = Object::from_catalogue(name, None).unwrap();
        let pose = stable_rest_poses(&object.mesh, &object.com, &RestPoseConfig::default())
            .unwrap()
            .remove(0);
        let scene = Scene::new(&model, &object, pose.body_to_world);
        let cands = sample_candidates(&object, &pose.body_to_world, 256, 0.015, 1).unwrap();
        let t = Instant::now();
        let (survivors, c) = enumerate_triples(&cands, &span, &prune);
        let dt = t.elapsed().as_secs_f64();
        println!(
            "{name}: {} candidates, stages 1-3: {} triples in {:.3} s = {:.0} triples/s \
             (passed: distance {}, friction {}, span {})",
            cands.len(),
            c.enumerated,
            dt,
            c.enumerated as f64 / dt,
            c.distance,
            c.friction,
            c.span
        );
        let cert = CertifyConfig::for_scene(&scene);
        let qps = QpStage {
            prune: WrenchConfig {
                mu: prune.mu,
                ..WrenchConfig::dataset(scene.object_radius)
            },
            j_max: prune.j_max,
            certificate: cert.wrench,
            certificate_j: cert.wrench_tol.max_j,
        };
        let sub = &survivors[..survivors.len().min(20_000)];
        let t = Instant::now();
        let (_, q) = select_attempts(sub, &cands, &scene.com_world, &qps, None).unwrap();
        let dt = t.elapsed().as_secs_f64();
        println!(
            "{name}: stage 4 (wrench QP at mu 0.4, then at 0.3 on the passes): {} triples in \
             {:.3} s = {:.0} triples/s (passed {}, closing at mu 0.3 {})",
            q.qp_tested,
            dt,
            q.qp_tested as f64 / dt,
            q.qp,
            q.closing
        );
    }

    let dir = tempfile::tempdir().unwrap();
    // The pipeline on the six real scans (issue 12's measure): the most probable rest pose,
    // 16 IK attempts per pose, the default 8 camera views.
    let assets = std::env::var_os("DEXGRASP_ASSETS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets")
        });
    let config = GenConfig {
        ycb_dir: Some(assets.join("ycb/meshes")),
        rest_poses: Some(1),
        max_ik_per_pose: Some(16),
        max_grasps_per_pose: None,
        ..GenConfig::preset(Preset::Default)
    };
    let opts = RunOptions {
        out: dir.path().join("bench.mcap"),
        threads: Some(threads),
        shard: None,
    };
    let cpu0 = common::cpu_seconds(libc::CLOCK_PROCESS_CPUTIME_ID);
    let r = gen_dataset::run(&config, &model, &opts, &|_| {}).unwrap();
    let cpu = common::cpu_seconds(libc::CLOCK_PROCESS_CPUTIME_ID) - cpu0;
    print!("{}", gen_dataset::summary_table(&r));
    let screened: u64 = r.objects.iter().map(|o| o.ik.screened).sum();
    let attempts: u64 = r.objects.iter().map(|o| o.ik.attempts).sum();
    let ik: u64 = r.objects.iter().map(|o| o.ik.ik_passed).sum();
    let planned_certified: u64 = r.objects.iter().map(|o| o.ik.certified).sum();
    let neighbours: u64 = r.objects.iter().map(|o| o.ik.neighbours).sum();
    let neighbours_certified: u64 = r.objects.iter().map(|o| o.ik.neighbours_certified).sum();
    let certified = planned_certified + neighbours_certified;
    println!(
        "pipeline, six real scans ({threads} threads): planning {:.2} s, IK phase {:.2} s, total {:.2} s wall, {cpu:.2} CPU-s",
        r.plan_seconds, r.unit_seconds, r.seconds
    );
    println!(
        "yield per stage: screened by IK's reach phase {screened} -> full IK attempts {attempts} ({:.2}) -> IK passed {ik} ({:.2}) -> certified {planned_certified} ({:.2} of attempts) -> neighbours tried {neighbours} -> certified {neighbours_certified} ({:.2}); {certified} certified grasps",
        attempts as f64 / screened.max(1) as f64,
        ik as f64 / attempts.max(1) as f64,
        planned_certified as f64 / attempts.max(1) as f64,
        neighbours_certified as f64 / neighbours.max(1) as f64,
    );
    println!(
        "certified grasps/s {:.3} wall (whole run), {:.3} wall (IK phase), {:.3} per CPU-second; IK attempts/s {:.2}",
        certified as f64 / r.seconds,
        certified as f64 / r.unit_seconds,
        certified as f64 / cpu,
        attempts as f64 / r.unit_seconds,
    );
    println!("peak_rss_mib {:.1}", peak_rss_mib());
}
