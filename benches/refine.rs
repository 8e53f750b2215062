//! Grasp refinement on the real scans: yield and time per attempt and per certified grasp.
//!
//! `cargo bench --bench refine [-- WORD]` prints, per scene (soup can upright, mustard bottle
//! upright and lying; only those whose label contains WORD when given), the yield (certified ÷
//! attempted), the total time per certified grasp (all refinement and certification time over
//! all attempts ÷ certified), and the median and p90 of the IK and bilevel times, solver runs,
//! evaluations and IK tip error, over all attempts and over the certified ones. One thread;
//! the scene setup (surface samples, the solvers' SDF grid) is timed separately.
//!
//! Placements are deterministic stand-ins for CVAE samples: three points around the vertical
//! through the centre of mass, at the angles (θ, θ+120°, θ+240°) or (θ, θ+160°, θ+200°), at the
//! COM height and ±1.5 cm, projected onto the surface by the pipeline.

use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Iso3, Point3, Real, Vec3};
use dexgrasp::optimisation::{refine, RefineConfig};
use std::path::PathBuf;
use std::time::Instant;

fn percentile(v: &mut [Real], p: Real) -> Real {
    if v.is_empty() {
        return Real::NAN;
    }
    v.sort_by(Real::total_cmp);
    v[((v.len() - 1) as Real * p).round() as usize]
}

fn placements(scene: &Scene) -> Vec<Vec<Point3>> {
    let c = scene.com_world;
    let mut out = Vec::new();
    for dz in [-0.015, 0.0, 0.015] {
        for k in 0..6 {
            let th = 60.0 * k as Real + 15.0;
            for spread in [[0.0, 120.0, 240.0], [0.0, 160.0, 200.0]] {
                out.push(
                    spread
                        .iter()
                        .map(|a: &Real| {
                            let t = (th + a).to_radians();
                            c + Vec3::new(0.12 * t.cos(), 0.12 * t.sin(), dz)
                        })
                        .collect(),
                );
            }
        }
    }
    out
}

/// What one attempt did.
struct Sample {
    ik_ms: Real,
    bilevel_ms: Real,
    ik_solves: usize,
    ik_evaluations: usize,
    bilevel_evaluations: usize,
    /// IK's tangential tip error, mm.
    ik_error_mm: Real,
    certified: bool,
}

/// "median M p90 P" of `f` over `samples`.
fn stat(samples: &[&Sample], f: impl Fn(&Sample) -> Real) -> String {
    let mut v: Vec<Real> = samples.iter().map(|s| f(s)).collect();
    format!(
        "median {:.2} p90 {:.2}",
        percentile(&mut v, 0.5),
        percentile(&mut v, 0.9)
    )
}

fn run(label: &str, model: &HandModel, object: &Object, body_to_world: Iso3) {
    let setup = Instant::now();
    let scene = Scene::new(model, object, body_to_world);
    scene.solver_object_collider();
    let setup_ms = 1e3 * setup.elapsed().as_secs_f64();
    let cfg = CertifyConfig::for_scene(&scene);
    let config = RefineConfig::default();
    let mut samples = Vec::new();
    let mut total = 0.0;
    let all = placements(&scene);
    for p in &all {
        let start = Instant::now();
        let Ok(out) = refine(&scene, p, &config, true) else {
            total += start.elapsed().as_secs_f64();
            continue;
        };
        let certified = certify(&scene, out.config(), &cfg)
            .map(|c| c.certified)
            .unwrap_or(false);
        total += start.elapsed().as_secs_f64();
        let bilevel = out.bilevel.as_ref();
        samples.push(Sample {
            ik_ms: 1e3 * out.ik.seconds(),
            bilevel_ms: 1e3 * bilevel.map_or(0.0, |b| b.stats.seconds),
            ik_solves: out.ik.solves(),
            ik_evaluations: out.ik.evaluations(),
            bilevel_evaluations: bilevel.map_or(0, |b| b.stats.evaluations),
            ik_error_mm: 1e3 * out.ik.position_error,
            certified,
        });
    }
    let every: Vec<&Sample> = samples.iter().collect();
    let good: Vec<&Sample> = samples.iter().filter(|s| s.certified).collect();
    let certified = good.len();
    println!(
        "refine {label}: yield {certified}/{} = {:.2}; ms per certified grasp {:.1} (all time \
         over all attempts, certify included, / certified); scene setup {setup_ms:.0} ms",
        all.len(),
        certified as Real / all.len() as Real,
        1e3 * total / certified.max(1) as Real,
    );
    for (what, set) in [("per attempt", &every), ("per certified grasp", &good)] {
        println!(
            "  {what} (n = {}): IK ms {}; bilevel ms {}; IK solves {}; IK evaluations {}; \
             bilevel evaluations {}; IK tip error mm {}",
            set.len(),
            stat(set, |s| s.ik_ms),
            stat(set, |s| s.bilevel_ms),
            stat(set, |s| s.ik_solves as Real),
            stat(set, |s| s.ik_evaluations as Real),
            stat(set, |s| s.bilevel_evaluations as Real),
            stat(set, |s| s.ik_error_mm),
        );
    }
}

fn main() {
    // `cargo bench --bench refine -- WORD` runs only the scenes whose label contains WORD.
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let wanted = |label: &str| only.is_empty() || only.iter().any(|w| label.contains(w.as_str()));
    // `$DEXGRASP_ASSETS`, else `../shared/assets` beside the repository (as the tests).
    let assets = std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets"));
    let ycb = assets.join("ycb/meshes");
    let model = HandModel::allegro_right();
    let can =
        Object::from_catalogue("005_tomato_soup_can", Some(&ycb)).expect("real soup can scan");
    let mustard =
        Object::from_catalogue("006_mustard_bottle", Some(&ycb)).expect("real mustard scan");
    let pose = |o: &Object, upright: bool| {
        let poses = stable_rest_poses(&o.mesh, &o.com, &Default::default()).expect("rest poses");
        // Both objects' long axis is body y: upright rests on a facet with normal ±y.
        poses
            .iter()
            .find(|p| (p.facet_normal_body.y.abs() > 0.9) == upright)
            .expect("pose")
            .body_to_world
    };
    for (label, object, upright) in [
        ("soup_can_upright", &can, true),
        ("mustard_upright", &mustard, true),
        ("mustard_lying", &mustard, false),
    ] {
        if wanted(label) {
            run(label, &model, object, pose(object, upright));
        }
    }
}
