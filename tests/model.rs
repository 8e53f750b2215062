//! The CVAE's pieces against independent references: FPS and ball query against brute force,
//! the KL term against numerical integration, output shapes, save/load round trip, and the
//! training loop (loss goes down, resume equals an uninterrupted run, determinism).
//! Run in release: `cargo test --release --test model`.

use burn::prelude::*;
use dexgrasp::math::{Point3, Vec3};
use dexgrasp::model::cvae::kl_divergence;
use dexgrasp::model::data::{build_batch, TrainCloud, TrainData, TrainGrasp};
use dexgrasp::model::prior::LatentPrior;
use dexgrasp::model::sampling::{ball_query, farthest_point_sample};
use dexgrasp::model::store::{ModelFile, FORMAT};
use dexgrasp::model::training::{self as train, Duration, LrSchedule, TrainConfig};
use dexgrasp::model::{cpu_device, CvaeConfig, CvaeNet, ModelError, Proposer, Variant};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn random_points(n: usize, rng: &mut impl Rng) -> Vec<[f32; 3]> {
    (0..n)
        .map(|_| {
            [
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            ]
        })
        .collect()
}

fn d2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum()
}

/// FPS by its definition: each new point maximises the distance to its nearest chosen point.
fn fps_brute(points: &[[f32; 3]], m: usize) -> Vec<usize> {
    let mut chosen = vec![0usize];
    while chosen.len() < m {
        let mut best = (0usize, -1.0f32);
        for (i, p) in points.iter().enumerate() {
            let near = chosen
                .iter()
                .map(|&c| d2(p, &points[c]))
                .fold(f32::INFINITY, f32::min);
            if near > best.1 {
                best = (i, near);
            }
        }
        chosen.push(best.0);
    }
    chosen
}

#[test]
fn farthest_point_sampling_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for &(n, m) in &[(200usize, 32usize), (1024, 128), (50, 50), (7, 10)] {
        let pts = random_points(n, &mut rng);
        let got = farthest_point_sample(&pts, m);
        assert_eq!(got, fps_brute(&pts, m.min(n)), "n = {n}, m = {m}");
        let mut sorted = got.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), got.len(), "FPS picked a point twice");
    }
    // Two far clusters: the second pick must come from the other cluster.
    let mut pts = vec![[0.0, 0.0, 0.0]; 5];
    pts.extend(vec![[1.0, 0.0, 0.0]; 5]);
    pts[7] = [1.1, 0.0, 0.0];
    assert_eq!(farthest_point_sample(&pts, 2), vec![0, 7]);
}

#[test]
fn ball_query_matches_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let pts = random_points(1024, &mut rng);
    let centres: Vec<[f32; 3]> = farthest_point_sample(&pts, 128)
        .into_iter()
        .map(|i| pts[i])
        .collect();
    for &(r, k) in &[(0.02f32, 64usize), (0.04, 128), (0.3, 16)] {
        let got = ball_query(&pts, &centres, r, k);
        assert_eq!(got.len(), centres.len() * k);
        for (i, c) in centres.iter().enumerate() {
            let inside: Vec<usize> = (0..pts.len()).filter(|&j| d2(&pts[j], c) < r * r).collect();
            let mut want: Vec<usize> = inside.iter().copied().take(k).collect();
            want.resize(k, inside[0]);
            assert_eq!(&got[i * k..(i + 1) * k], &want[..], "centroid {i}, r = {r}");
            assert!(got[i * k..(i + 1) * k]
                .iter()
                .all(|&j| d2(&pts[j], c) < r * r));
        }
    }
}

#[test]
fn kl_term_matches_numerical_integration() {
    // D_KL(N(μ, σ²) ‖ N(0, 1)) = ∫ p log(p/q) dx per dimension, summed, averaged over rows.
    let mu = [[0.3f32, -1.2, 0.0], [2.0, 0.5, -0.7]];
    let logvar = [[-0.5f32, 0.8, 0.0], [0.3, -2.0, 1.1]];
    let quad = |m: f64, lv: f64| {
        let s = (0.5 * lv).exp();
        let (a, b, n) = (m - 12.0 * s, m + 12.0 * s, 200_000);
        let h = (b - a) / n as f64;
        (0..n)
            .map(|i| {
                let x = a + (i as f64 + 0.5) * h;
                let p =
                    (-(x - m).powi(2) / (2.0 * s * s)).exp() / (s * (std::f64::consts::TAU).sqrt());
                let q = (-x * x / 2.0).exp() / (std::f64::consts::TAU).sqrt();
                p * (p / q).ln() * h
            })
            .sum::<f64>()
    };
    let want: f64 = (0..2)
        .map(|r| {
            (0..3)
                .map(|j| quad(mu[r][j] as f64, logvar[r][j] as f64))
                .sum::<f64>()
        })
        .sum::<f64>()
        / 2.0;
    let device = cpu_device();
    let t = |v: [[f32; 3]; 2]| Tensor::<2>::from_data(TensorData::new(v.concat(), [2, 3]), &device);
    let got = kl_divergence(t(mu), t(logvar)).into_scalar::<f32>() as f64;
    assert!(
        (got - want).abs() < 1e-4 * want.max(1.0),
        "KL {got} vs quadrature {want}"
    );
    // Zero exactly at the prior.
    let zero = kl_divergence(t([[0.0; 3]; 2]), t([[0.0; 3]; 2])).into_scalar::<f32>();
    assert_eq!(zero, 0.0);
}

/// A tiny world-frame training set: spheres of three radii resting on the table, with grasps
/// of three points on the sphere's equator at a random phase.
fn sphere_data(clouds: usize, grasps_per_cloud: usize, points: usize, seed: u64) -> TrainData {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut data = TrainData::default();
    for c in 0..clouds {
        let r = [0.03, 0.045, 0.06][c % 3];
        let centre = Vec3::new(rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2), r);
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        for _ in 0..points {
            let z: f64 = rng.random_range(-1.0..1.0);
            let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let n = Vec3::new(
                (1.0 - z * z).sqrt() * phi.cos(),
                (1.0 - z * z).sqrt() * phi.sin(),
                z,
            );
            pts.push(Point3::from(centre + r * n));
            nrm.push(n);
        }
        data.clouds.push(TrainCloud {
            object: format!("sphere_{}", c % 3),
            points: pts,
            normals: nrm,
        });
        for _ in 0..grasps_per_cloud {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let tip = |k: f64| {
                let t = a + k * std::f64::consts::TAU / 3.0;
                Point3::from(centre + r * Vec3::new(t.cos(), t.sin(), 0.0))
            };
            data.grasps.push(TrainGrasp {
                cloud: c,
                views: vec![],
                contacts: [tip(0.0), tip(1.0), tip(2.0)],
            });
        }
    }
    data
}

fn tiny_config(variant: Variant, steps: u64) -> TrainConfig {
    TrainConfig {
        cvae: CvaeConfig::tiny(variant),
        batch: 8,
        grasps_per_cloud: 4,
        learning_rate: 1e-3,
        duration: Duration::Steps(steps),
        seed: 7,
        val_fraction: 0.2,
        val_every: 5,
        checkpoint_every: 5,
        ..TrainConfig::default()
    }
}

#[test]
fn model_output_is_nine_numbers_per_sample() {
    let device = cpu_device();
    for variant in [Variant::PerGrasp, Variant::SharedCloud] {
        let cfg = CvaeConfig::tiny(variant);
        let net = CvaeNet::new(&cfg, &mut ChaCha8Rng::seed_from_u64(0), &device);
        let file = ModelFile {
            format: FORMAT.into(),
            cvae: cfg.clone(),
            steps: 0,
            val_recon_cm: None,
            val_mae_cm: None,
            latent_prior: None,
        };
        let proposer = Proposer::from_net(file, &net, &device);
        let data = sphere_data(1, 0, 300, 3);
        let out = proposer
            .sample(&data.clouds[0].points, &data.clouds[0].normals, 70, 5)
            .unwrap();
        assert_eq!(out.len(), 70, "{variant:?}");
        assert!(out
            .iter()
            .flatten()
            .all(|p| p.iter().all(|v| v.is_finite())));
        assert!(proposer
            .sample(&data.clouds[0].points, &data.clouds[0].normals, 0, 5)
            .unwrap()
            .is_empty());

        // The training forward pass: [B, 9] predictions.
        let tcfg = tiny_config(variant, 1);
        let data = sphere_data(2, 4, 300, 4);
        let batch = build_batch(
            &data,
            &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]],
            &tcfg,
            &mut ChaCha8Rng::seed_from_u64(1),
        );
        let t = batch.to_tensors(&tcfg.cvae, &device);
        let fwd = net.forward(&tcfg.cvae, &t, false);
        assert_eq!(fwd.prediction.dims(), [8, 9]);
        assert_eq!(fwd.mu.dims(), [8, 3]);
    }
}

/// The step's gradient, summed over parallel sub-batches, against one backward pass over the
/// whole batch (Eq. 3 is a mean over rows, so the two agree up to float rounding).
#[test]
fn split_step_gradient_equals_the_whole_batch_gradient() {
    use burn::module::{Module, ModuleVisitor, Param};
    use burn::optim::GradientsParams;
    use dexgrasp::model::cvae::loss;

    struct Compare<'a> {
        split: &'a GradientsParams,
        whole: &'a GradientsParams,
        params: usize,
        worst: f32,
    }
    impl ModuleVisitor for Compare<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            let a = self.split.get::<D>(param.id).expect("split gradient");
            let b = self.whole.get::<D>(param.id).expect("whole-batch gradient");
            let scale = b.clone().abs().max().into_scalar::<f32>().max(1e-6);
            let diff = (a - b).abs().max().into_scalar::<f32>();
            self.worst = self.worst.max(diff / scale);
            self.params += 1;
        }
    }

    let device = cpu_device().autodiff();
    for variant in [Variant::PerGrasp, Variant::SharedCloud] {
        let mut cfg = tiny_config(variant, 1);
        cfg.kl_weight = 0.5;
        let data = sphere_data(5, 4, 300, 9);
        // Unequal clouds: the sub-batches get different row counts and weights.
        let groups = [
            vec![0, 1, 2],
            vec![4],
            vec![8, 9, 10, 11],
            vec![12, 13],
            vec![16],
        ];
        let batch = build_batch(&data, &groups, &cfg, &mut ChaCha8Rng::seed_from_u64(3));
        assert!(batch.split(train::STEP_REPLICAS).len() > 1);
        let net = CvaeNet::new(&cfg.cvae, &mut ChaCha8Rng::seed_from_u64(2), &device);

        let (split, terms) = train::step_gradients(&net, &cfg, &batch, &device);
        let t = batch.to_tensors(&cfg.cvae, &device);
        let l = loss(
            &net.forward(&cfg.cvae, &t, false),
            t.grasps.clone().unwrap(),
            cfg.kl_weight,
        );
        let total = l.total.clone().into_scalar::<f32>() as f64;
        // The step weighs the KL term by the config's α, not the original code's constant.
        let weighed = 10.0 * terms.recon + cfg.kl_weight as f64 * terms.kl;
        assert!(
            (terms.total - weighed).abs() < 1e-5 * weighed.abs().max(1.0),
            "{variant:?}: {} against 10 · {} + α · {}",
            terms.total,
            terms.recon,
            terms.kl
        );
        let whole = GradientsParams::from_grads(l.total.backward(), &net);

        assert!(
            (terms.total - total).abs() < 1e-5 * total.abs().max(1.0),
            "{variant:?}"
        );
        let mut cmp = Compare {
            split: &split,
            whole: &whole,
            params: 0,
            worst: 0.0,
        };
        net.visit(&mut cmp);
        assert!(cmp.params > 10, "{variant:?}: {} parameters", cmp.params);
        assert!(
            cmp.worst < 1e-4,
            "{variant:?}: relative gradient error {}",
            cmp.worst
        );
    }
}

#[test]
fn training_reduces_the_loss_and_round_trips_through_the_model_folder() {
    let data = sphere_data(6, 10, 400, 11);
    for variant in [Variant::PerGrasp, Variant::SharedCloud] {
        let dir = tempfile::tempdir().unwrap();
        let config = tiny_config(variant, 40);
        let report = train::run(&data, &config, dir.path(), false, &cpu_device(), |_| {}).unwrap();
        let h = &report.history;
        assert_eq!(h.len(), 8, "{variant:?}: one log row per 5 steps");
        let (first, last) = (h[0].loss, h[h.len() - 1].loss);
        assert!(last < 0.7 * first, "{variant:?}: loss {first} -> {last}");
        assert!(report.val_recon_cm.is_finite() && report.val_recon_cm > 0.0);
        for f in [
            "weights.bpk",
            "config.json",
            "loss.csv",
            "loss.png",
            "checkpoint/state.json",
        ] {
            assert!(dir.path().join(f).is_file(), "{variant:?}: {f} missing");
        }
        let csv = std::fs::read_to_string(dir.path().join("loss.csv")).unwrap();
        assert_eq!(csv.lines().count(), 9);
        assert!(std::fs::read(dir.path().join("loss.png"))
            .unwrap()
            .starts_with(b"\x89PNG"));

        // Load the folder twice: identical samples, and the same as for the same seed again.
        let a = Proposer::load(dir.path()).unwrap();
        let b = Proposer::load(dir.path()).unwrap();
        let c = &data.clouds[0];
        let sa = a.sample(&c.points, &c.normals, 10, 99).unwrap();
        assert_eq!(sa, b.sample(&c.points, &c.normals, 10, 99).unwrap());
        assert_eq!(sa, a.sample(&c.points, &c.normals, 10, 99).unwrap());
        assert_ne!(sa, a.sample(&c.points, &c.normals, 10, 100).unwrap());
        assert_eq!(a.model_file().val_recon_cm, Some(report.val_recon_cm));
        // Training fits the aggregate posterior (prior::fit_on) and the folder keeps it; a
        // loaded model draws from the paper's N(0, I) unless asked for the fitted prior,
        // which draws other placements from the same seed.
        let prior = a.model_file().latent_prior.clone().expect("a fitted prior");
        assert!(prior.is_valid_for(3) && prior.grasps > 0, "{prior:?}");
        assert_eq!(a.prior(), &LatentPrior::standard(3));
        let fitted = a.clone().with_fitted_prior();
        assert_eq!(fitted.prior(), &prior);
        assert_ne!(sa, fitted.sample(&c.points, &c.normals, 10, 99).unwrap());
        // It keeps every fitted grasp's posterior, and drawing from their mixture gives yet
        // other placements, the same again for the same seed.
        assert_eq!(prior.posteriors.len(), prior.grasps);
        let mixture = a.clone().with_posterior_mixture();
        let sm = mixture.sample(&c.points, &c.normals, 10, 99).unwrap();
        assert_eq!(sm, mixture.sample(&c.points, &c.normals, 10, 99).unwrap());
        assert_ne!(sm, sa);
        assert_ne!(sm, fitted.sample(&c.points, &c.normals, 10, 99).unwrap());
        // The loaded weights give the validation figure training reported.
        // (Same net → same number; checked through a second run from the checkpoint below.)
    }
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let data = sphere_data(4, 8, 300, 21);
    let whole = tempfile::tempdir().unwrap();
    let parts = tempfile::tempdir().unwrap();
    let config = tiny_config(Variant::SharedCloud, 10);
    let a = train::run(&data, &config, whole.path(), false, &cpu_device(), |_| {}).unwrap();
    let first = TrainConfig {
        duration: Duration::Steps(5),
        ..config.clone()
    };
    train::run(&data, &first, parts.path(), false, &cpu_device(), |_| {}).unwrap();
    let b = train::run(&data, &config, parts.path(), true, &cpu_device(), |_| {}).unwrap();
    assert_eq!(b.resumed_from, 5);
    assert_eq!(b.steps_this_run, 5);
    assert_eq!(a.history, b.history);
    assert_eq!(a.val_recon_cm, b.val_recon_cm);
    let c = &data.clouds[1];
    let pa = Proposer::load(whole.path())
        .unwrap()
        .sample(&c.points, &c.normals, 5, 1)
        .unwrap();
    let pb = Proposer::load(parts.path())
        .unwrap()
        .sample(&c.points, &c.normals, 5, 1)
        .unwrap();
    assert_eq!(pa, pb);

    // A different config cannot resume this checkpoint.
    let other = TrainConfig {
        batch: 4,
        ..config.clone()
    };
    let err = train::run(&data, &other, parts.path(), true, &cpu_device(), |_| {}).unwrap_err();
    assert!(
        err.to_string().contains("different training config"),
        "{err}"
    );

    // Under the cosine schedule every step's rate depends on the run's length: a checkpoint of
    // a 5-step run cannot grow into a 10-step one.
    let cosine = tempfile::tempdir().unwrap();
    let short = TrainConfig {
        lr_schedule: LrSchedule::Cosine,
        ..first
    };
    train::run(&data, &short, cosine.path(), false, &cpu_device(), |_| {}).unwrap();
    let long = TrainConfig {
        lr_schedule: LrSchedule::Cosine,
        ..config
    };
    let err = train::run(&data, &long, cosine.path(), true, &cpu_device(), |_| {}).unwrap_err();
    assert!(err.to_string().contains("--lr-schedule cosine"), "{err}");
}

#[test]
fn bad_inputs_are_clear_errors() {
    let device = cpu_device();
    let cfg = CvaeConfig::tiny(Variant::PerGrasp);
    let net = CvaeNet::new(&cfg, &mut ChaCha8Rng::seed_from_u64(0), &device);
    let file = ModelFile {
        format: FORMAT.into(),
        cvae: cfg,
        steps: 0,
        val_recon_cm: None,
        val_mae_cm: None,
        latent_prior: None,
    };
    let p = Proposer::from_net(file, &net, &device);
    let mut data = sphere_data(1, 0, 50, 1);
    let c = &mut data.clouds[0];
    assert!(matches!(
        p.sample(&[], &[], 3, 0),
        Err(ModelError::Cloud(_))
    ));
    let e = p.sample(&c.points, &c.normals[..10], 3, 0).unwrap_err();
    assert!(e.to_string().contains("50 points but 10 normals"), "{e}");
    c.points[3].x = f64::NAN;
    let e = p.sample(&c.points, &c.normals, 3, 0).unwrap_err();
    assert!(e.to_string().contains("point 3 is not finite"), "{e}");

    let dir = tempfile::tempdir().unwrap();
    let e = Proposer::load(dir.path()).unwrap_err();
    assert!(e.to_string().contains("config.json"), "{e}");
    std::fs::write(dir.path().join("config.json"), "{\"format\": \"other\"}").unwrap();
    let e = Proposer::load(dir.path()).unwrap_err();
    assert!(
        e.to_string().contains("config.json") && e.to_string().contains("train --out"),
        "{e}"
    );
    // A prior of the wrong size is refused by name, with the fix.
    let mut bad = ModelFile {
        format: FORMAT.into(),
        cvae: CvaeConfig::tiny(Variant::PerGrasp),
        steps: 0,
        val_recon_cm: None,
        val_mae_cm: None,
        latent_prior: Some(LatentPrior::standard(2)),
    };
    let text = serde_json::to_string(&bad).unwrap();
    let e = dexgrasp::model::store::parse_model_file(&text, &dir.path().join("config.json"))
        .unwrap_err();
    assert!(
        e.to_string().contains("latent_prior") && e.to_string().contains("remove the field"),
        "{e}"
    );
    bad.latent_prior = Some(LatentPrior::standard(3));
    let text = serde_json::to_string(&bad).unwrap();
    assert!(dexgrasp::model::store::parse_model_file(&text, Path::new("config.json")).is_ok());

    let data = sphere_data(1, 1, 50, 1);
    let e = train::run(
        &data,
        &tiny_config(Variant::PerGrasp, 2),
        dir.path(),
        false,
        &device,
        |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("at least 2"), "{e}");
    let data = sphere_data(3, 2, 50, 1);
    let holdout = TrainConfig {
        holdout_object: Some("banana".into()),
        ..tiny_config(Variant::PerGrasp, 2)
    };
    let e = train::run(&data, &holdout, dir.path(), false, &device, |_| {}).unwrap_err();
    assert!(
        e.to_string().contains("banana") && e.to_string().contains("sphere_0"),
        "{e}"
    );
}

/// The fused normalisation + ReLU against burn's own `relu(layer_norm(x))`, in value and in
/// the gradients of `x`, `γ` and `β`, on more rows than one parallel chunk holds, with rows
/// the ReLU clips, on an autodiff device and on a plain one.
#[test]
fn fused_layer_norm_relu_matches_burns_composition_in_value_and_gradient() {
    use burn::module::Param;
    use burn::nn::LayerNormConfig;
    use burn::tensor::activation::relu;
    use dexgrasp::model::fused::fused_layer_norm_relu;

    fn max_diff<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> (f32, f32) {
        let scale = b.clone().abs().max().into_scalar::<f32>();
        ((a - b).abs().max().into_scalar::<f32>(), scale)
    }

    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for (rows, width) in [(700, 32), (9, 5), (300, 512)] {
        let mut draw = |n: usize, lo: f32, hi: f32| {
            (0..n)
                .map(|_| rng.random_range(lo..hi))
                .collect::<Vec<f32>>()
        };
        let x_values = draw(rows * width, -3.0, 5.0);
        let weights = draw(rows * width, -1.0, 1.0);
        let gamma = draw(width, 0.5, 1.5);
        let beta = draw(width, -0.8, 0.8);
        let eps = 1e-5;

        let device = cpu_device().autodiff();
        let mut norm = LayerNormConfig::new(width).with_epsilon(eps).init(&device);
        norm.gamma = Param::from_tensor(Tensor::from_data(
            TensorData::new(gamma.clone(), [width]),
            &device,
        ));
        norm.beta = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(beta.clone(), [width]),
            &device,
        )));
        let x = || {
            Tensor::<3>::from_data(TensorData::new(x_values.clone(), [1, rows, width]), &device)
                .require_grad()
        };
        let w = Tensor::<3>::from_data(TensorData::new(weights.clone(), [1, rows, width]), &device);

        let (x_fused, x_ref) = (x(), x());
        let y_fused = fused_layer_norm_relu(x_fused.clone(), &norm, eps)
            .expect("the fused operation runs on flex with autodiff");
        let y_ref = relu(norm.forward(x_ref.clone()));
        let clipped = y_ref
            .clone()
            .equal_elem(0.0)
            .int()
            .sum()
            .into_scalar::<i64>();
        assert!(
            clipped > 0 && clipped < (rows * width) as i64,
            "{clipped} clipped"
        );
        let (d, s) = max_diff(y_fused.clone(), y_ref.clone());
        assert!(d <= 1e-5 * s.max(1.0), "{rows}×{width}: value error {d}");

        let g_fused = (y_fused * w.clone()).sum().backward();
        let g_ref = (y_ref * w).sum().backward();
        for (name, a, b) in [
            (
                "x",
                x_fused.grad(&g_fused).unwrap(),
                x_ref.grad(&g_ref).unwrap(),
            ),
            (
                "γ",
                norm.gamma.val().grad(&g_fused).unwrap().unsqueeze::<3>(),
                norm.gamma.val().grad(&g_ref).unwrap().unsqueeze::<3>(),
            ),
            (
                "β",
                norm.beta
                    .as_ref()
                    .unwrap()
                    .val()
                    .grad(&g_fused)
                    .unwrap()
                    .unsqueeze::<3>(),
                norm.beta
                    .as_ref()
                    .unwrap()
                    .val()
                    .grad(&g_ref)
                    .unwrap()
                    .unsqueeze::<3>(),
            ),
        ] {
            let (d, s) = max_diff(a, b);
            assert!(s > 1e-3, "{name}: gradient {s}");
            assert!(d <= 1e-4 * s, "{rows}×{width}: ∂/∂{name} error {d} of {s}");
        }

        // Without autodiff (inference).
        let plain = cpu_device();
        let mut norm_plain = LayerNormConfig::new(width).with_epsilon(eps).init(&plain);
        norm_plain.gamma =
            Param::from_tensor(Tensor::from_data(TensorData::new(gamma, [width]), &plain));
        norm_plain.beta = Some(Param::from_tensor(Tensor::from_data(
            TensorData::new(beta, [width]),
            &plain,
        )));
        let xp = Tensor::<2>::from_data(TensorData::new(x_values.clone(), [rows, width]), &plain);
        let yp = fused_layer_norm_relu(xp.clone(), &norm_plain, eps)
            .expect("the fused operation runs on flex");
        let (d, s) = max_diff(yp, relu(norm_plain.forward(xp)));
        assert!(
            d <= 1e-5 * s.max(1.0),
            "{rows}×{width} plain: value error {d}"
        );
    }
}

/// The fused group max against burn's `max_dim`, in value and gradient (continuous random
/// values: no ties, so both pick the same element), on more groups than one parallel chunk.
#[test]
fn fused_group_max_matches_burns_max_dim_in_value_and_gradient() {
    use dexgrasp::model::fused::fused_group_max;

    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for [groups, samples, width] in [[600, 16, 8], [3, 1, 5], [4, 1024, 256]] {
        let n = groups * samples * width;
        let h_values: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let weights: Vec<f32> = (0..groups * width)
            .map(|_| rng.random_range(0.5..1.5))
            .collect();
        let device = cpu_device().autodiff();
        let h = || {
            Tensor::<3>::from_data(
                TensorData::new(h_values.clone(), [groups, samples, width]),
                &device,
            )
            .require_grad()
        };
        let w = Tensor::<2>::from_data(TensorData::new(weights, [groups, width]), &device);
        let (h_fused, h_ref) = (h(), h());
        let y_fused = fused_group_max(h_fused.clone()).expect("fused on flex with autodiff");
        let y_ref: Tensor<2> = h_ref.clone().max_dim(1).reshape([groups, width]);
        let diff = (y_fused.clone() - y_ref.clone())
            .abs()
            .max()
            .into_scalar::<f32>();
        assert_eq!(diff, 0.0, "{groups}×{samples}×{width}: values");
        let g_fused = h_fused
            .grad(&(y_fused * w.clone()).sum().backward())
            .unwrap();
        let g_ref = h_ref.grad(&(y_ref * w).sum().backward()).unwrap();
        let nonzero = g_fused
            .clone()
            .not_equal_elem(0.0)
            .int()
            .sum()
            .into_scalar::<i64>();
        assert_eq!(
            nonzero,
            (groups * width) as i64,
            "one element per (group, channel)"
        );
        let diff = (g_fused - g_ref).abs().max().into_scalar::<f32>();
        assert_eq!(diff, 0.0, "{groups}×{samples}×{width}: gradient");

        let plain = cpu_device();
        let hp =
            Tensor::<3>::from_data(TensorData::new(h_values, [groups, samples, width]), &plain);
        let yp = fused_group_max(hp.clone()).expect("fused on flex");
        let ref_p: Tensor<2> = hp.max_dim(1).reshape([groups, width]);
        assert_eq!((yp - ref_p).abs().max().into_scalar::<f32>(), 0.0);
    }
}

/// The fused operations give the same bits on one thread as on several: rows run in fixed
/// chunks and the chunks' `∂γ`, `∂β` sums are added in chunk order.
#[test]
fn fused_operations_do_not_depend_on_the_thread_count() {
    use burn::nn::LayerNormConfig;
    use dexgrasp::model::fused::{fused_group_max, fused_layer_norm_relu};

    let (groups, samples, width) = (300, 8, 24);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let values: Vec<f32> = (0..groups * samples * width)
        .map(|_| rng.random_range(-2.0..3.0))
        .collect();
    let run = || {
        let device = cpu_device().autodiff();
        let norm = LayerNormConfig::new(width).init(&device);
        let x = Tensor::<3>::from_data(
            TensorData::new(values.clone(), [groups, samples, width]),
            &device,
        )
        .require_grad();
        let y = fused_layer_norm_relu(x.clone(), &norm, 1e-5).expect("fused on flex");
        let m = fused_group_max(y).expect("fused on flex");
        let grads = (m.clone() * m.clone()).sum().backward();
        let bits = |t: Tensor<1>| -> Vec<u32> {
            t.into_data()
                .try_to_vec::<f32>()
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect()
        };
        (
            bits(m.reshape([groups * width])),
            bits(x.grad(&grads).unwrap().reshape([groups * samples * width])),
            bits(norm.gamma.val().grad(&grads).unwrap()),
        )
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(run);
    let four = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(run);
    assert!(one.2.iter().any(|&b| b != 0), "a non-zero ∂γ");
    assert!(
        one == four,
        "the fused results differ between 1 and 4 threads"
    );
}
