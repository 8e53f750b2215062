//! Grasp refinement on the real scans: yield and time per attempt and per certified grasp.
//!
//! `cargo bench --bench refine [-- WORD]` prints, per scene (soup can upright, mustard bottle
//! upright and lying; only those whose label contains WORD when given), the yield (certified ÷
//! attempted), the total time per certified grasp (all refinement and certification time over
//! all attempts ÷ certified), and the median and p90 of the IK and bilevel times, solver runs,
//! evaluations and IK tip error, over all attempts and over the certified ones. Times are the
//! CPU time of the bench's one thread (`CLOCK_THREAD_CPUTIME_ID`), so other load on the machine
//! does not inflate them; the scene setup (surface samples, the solvers' SDF grid, which is
//! built on all cores) is reported separately.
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
use dexgrasp::optimisation::{project_placement, solve_bilevel, solve_ik, RefineConfig};
use std::path::PathBuf;

mod common;

/// CPU seconds used by this thread so far (immune to other processes on a shared machine).
fn cpu_seconds() -> Real {
    common::cpu_seconds(libc::CLOCK_THREAD_CPUTIME_ID)
}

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
    let setup = cpu_seconds();
    let scene = Scene::new(model, object, body_to_world);
    scene.solver_object_collider();
    let setup_ms = 1e3 * (cpu_seconds() - setup);
    let cfg = CertifyConfig::for_scene(&scene);
    let config = RefineConfig::default();
    let mut samples = Vec::new();
    let mut total = 0.0;
    let all = placements(&scene);
    for p in &all {
        // refine() step by step, so that IK and the bilevel step get their own CPU times.
        let t0 = cpu_seconds();
        let Ok(projected) = project_placement(&scene, p) else {
            total += cpu_seconds() - t0;
            continue;
        };
        let Ok(ik) = solve_ik(&scene, &projected, &config) else {
            total += cpu_seconds() - t0;
            continue;
        };
        let t1 = cpu_seconds();
        let bilevel = solve_bilevel(&scene, &ik.config, &ik.targets, &config).ok();
        let t2 = cpu_seconds();
        let q = bilevel.as_ref().map_or(&ik.config, |b| &b.config);
        let certified = certify(&scene, q, &cfg)
            .map(|c| c.certified)
            .unwrap_or(false);
        total += cpu_seconds() - t0;
        samples.push(Sample {
            ik_ms: 1e3 * (t1 - t0),
            bilevel_ms: 1e3 * (t2 - t1),
            ik_solves: ik.solves(),
            ik_evaluations: ik.evaluations(),
            bilevel_evaluations: bilevel.as_ref().map_or(0, |b| b.stats.evaluations),
            ik_error_mm: 1e3 * ik.position_error,
            certified,
        });
    }
    let every: Vec<&Sample> = samples.iter().collect();
    let good: Vec<&Sample> = samples.iter().filter(|s| s.certified).collect();
    let certified = good.len();
    println!(
        "refine {label}: yield {certified}/{} = {:.2}; CPU ms per certified grasp {:.1} \
         (all CPU time over all attempts, certify included, / certified); scene setup \
         {setup_ms:.0} CPU ms (threads other than this one not counted)",
        all.len(),
        certified as Real / all.len() as Real,
        1e3 * total / certified.max(1) as Real,
    );
    for (what, set) in [("per attempt", &every), ("per certified grasp", &good)] {
        println!(
            "  {what} (n = {}): IK CPU ms {}; bilevel CPU ms {}; IK solves {}; IK evaluations {}; \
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
