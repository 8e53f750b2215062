//! Training throughput of the CVAE on CPU at the paper's model size (1024 points, SA
//! 128/32/global, FC 512, latent 3), batch 32, for both variants:
//! - `per_grasp`: encoder and decoder each run PointNet++ on every grasp's cloud;
//! - `shared_cloud`: one PointNet++ pass per cloud, shared by 8 grasps (4 clouds per batch).
//!
//! Also times one batch's grouping (FPS + ball query, plain Rust) and inference sampling.
//! `cargo bench --bench model [-- shared|per]` (set `RAYON_NUM_THREADS` to fix the thread count,
//! `BENCH_STEPS` the timed steps, default 5).
//! Prints grasps (training samples) per second.

use dexgrasp::math::{Point3, Vec3};
use dexgrasp::model::data::{build_batch, TrainCloud, TrainData, TrainGrasp};
use dexgrasp::model::data::{subsample_centred, GroupedCloud};
use dexgrasp::model::store::{ModelFile, FORMAT};
use dexgrasp::model::training::{self as train, TrainConfig};
use dexgrasp::model::{cpu_device, keep_freed_memory, CvaeConfig, CvaeNet, Proposer, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

fn cylinder_data(clouds: usize, grasps: usize) -> TrainData {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut data = TrainData::default();
    for c in 0..clouds {
        let (r, h) = (0.033, 0.1);
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for _ in 0..2048 {
            let t: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            points.push(Point3::new(
                r * t.cos(),
                r * t.sin(),
                rng.random_range(0.0..h),
            ));
            normals.push(Vec3::new(t.cos(), t.sin(), 0.0));
        }
        data.clouds.push(TrainCloud {
            object: format!("can_{c}"),
            points,
            normals,
        });
        for _ in 0..grasps {
            let t: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let z = rng.random_range(0.02..0.08);
            let tip = |a: f64| Point3::new(r * (t + a).cos(), r * (t + a).sin(), z);
            data.grasps.push(TrainGrasp {
                views: vec![],
                cloud: c,
                contacts: [tip(0.0), tip(2.1), tip(-2.1)],
            });
        }
    }
    data
}

fn bench_training(variant: Variant, data: &TrainData, steps: usize) {
    let config = TrainConfig {
        cvae: CvaeConfig {
            variant,
            ..CvaeConfig::default()
        },
        batch: 32,
        grasps_per_cloud: 8,
        ..TrainConfig::default()
    };
    let device = cpu_device().autodiff();
    let mut net = CvaeNet::new(&config.cvae, &mut ChaCha8Rng::seed_from_u64(1), &device);
    let mut optim = train::adam(&config);
    let groups: Vec<Vec<usize>> = match variant {
        Variant::PerGrasp => (0..32).map(|g| vec![g * 7 % data.grasps.len()]).collect(),
        Variant::SharedCloud => (0..4)
            .map(|c| (0..8).map(|g| c * 64 + g).collect())
            .collect(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let t_group = Instant::now();
    let batch = build_batch(data, &groups, &config, &mut rng);
    let group_ms = 1e3 * t_group.elapsed().as_secs_f64();
    // Warm-up (allocator, thread pool).
    (net, _) = train::train_step(
        net,
        &mut optim,
        &config,
        config.learning_rate,
        &batch,
        &device,
    );
    let t0 = Instant::now();
    let mut build = 0.0;
    let mut last = 0.0;
    for _ in 0..steps {
        let tb = Instant::now();
        let batch = build_batch(data, &groups, &config, &mut rng);
        build += tb.elapsed().as_secs_f64();
        let (n, l) = train::train_step(
            net,
            &mut optim,
            &config,
            config.learning_rate,
            &batch,
            &device,
        );
        net = n;
        last = l.total;
    }
    let secs = t0.elapsed().as_secs_f64();
    let net_secs = secs - build;
    println!(
        "train {:<12} batch 32: {:7.1} ms/step, {:6.1} grasps/s; network only (forward + backward + Adam) {:7.1} ms/step, {:6.1} grasps/s; batch building {:.1} ms/step (first {:.1} ms); loss {:.3}",
        format!("{variant:?}"),
        1e3 * secs / steps as f64,
        32.0 * steps as f64 / secs,
        1e3 * net_secs / steps as f64,
        32.0 * steps as f64 / net_secs,
        1e3 * build / steps as f64,
        group_ms,
        last
    );
}

fn main() {
    let threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into());
    // DEXGRASP_GLIBC_DEFAULT=1 leaves glibc's thresholds, for the before/after ratio.
    let kept = std::env::var_os("DEXGRASP_GLIBC_DEFAULT").is_none() && keep_freed_memory();
    println!("model bench: paper-size CVAE, 1024 points, CPU (burn flex), threads: {threads}, freed memory kept: {kept}");
    let data = cylinder_data(4, 64);
    let steps: usize = std::env::var("BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    // `cargo bench --bench model -- shared` (or `per`) times one variant only.
    let filter = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(|a| a.to_lowercase());
    let chosen = |v: Variant| {
        filter
            .as_ref()
            .is_none_or(|f| format!("{v:?}").to_lowercase().contains(f.as_str()))
    };
    for variant in [Variant::PerGrasp, Variant::SharedCloud] {
        if chosen(variant) {
            bench_training(variant, &data, steps);
        }
    }

    let cfg = CvaeConfig::default();
    let c = &data.clouds[0];
    let t = Instant::now();
    let reps = 20;
    for s in 0..reps {
        let (cloud, _) = subsample_centred(
            &c.points,
            &c.normals,
            cfg.num_points,
            &mut ChaCha8Rng::seed_from_u64(s),
        );
        std::hint::black_box(GroupedCloud::new(cloud, &cfg));
    }
    println!(
        "grouping (subsample + FPS + ball query, 3 levels): {:.2} ms per cloud",
        1e3 * t.elapsed().as_secs_f64() / reps as f64
    );

    for variant in [Variant::PerGrasp, Variant::SharedCloud] {
        if !chosen(variant) {
            continue;
        }
        let cfg = CvaeConfig {
            variant,
            ..CvaeConfig::default()
        };
        let device = cpu_device();
        let net = CvaeNet::new(&cfg, &mut ChaCha8Rng::seed_from_u64(0), &device);
        let p = Proposer::from_net(
            ModelFile {
                format: FORMAT.into(),
                cvae: cfg,
                steps: 0,
                val_recon_cm: None,
                val_mae_cm: None,
                latent_prior: None,
            },
            &net,
            &device,
        );
        let _ = p.sample(&c.points, &c.normals, 8, 0);
        let t = Instant::now();
        let n = 64;
        let _ = p.sample(&c.points, &c.normals, n, 1).expect("sample");
        println!(
            "sample {:<12}: {:.1} ms for {n} proposals",
            format!("{variant:?}"),
            1e3 * t.elapsed().as_secs_f64()
        );
    }
}
