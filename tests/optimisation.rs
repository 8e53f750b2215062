//! Projection, IK and the bilevel step of §3.4 on the soup can, checked by recomputing every
//! constraint from the final configuration, and by `certify` after the whole refinement.

mod common;

use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::collision::min_clearance;
use dexgrasp::hand::{HandConfig, HandModel, Kinematics};
use dexgrasp::math::{Iso3, Point3, Real};
use dexgrasp::optimisation::ik::wrist_seeds;
use dexgrasp::optimisation::{
    project_placement, reach_from, refine, solve_ik, OptimisationError, RefineConfig,
};
use dexgrasp::wrench::contact::tip_contact;
use dexgrasp::wrench::qp::solve_wrench;
use dexgrasp::wrench::WrenchConfig;

const EPSILON: Real = 1e-7;

fn upright_can() -> (Object, Iso3) {
    common::upright_soup_can()
}

/// Points on the can's side at mid-height, at these angles (degrees) about its axis (body y).
fn ring(scene: &Scene, degrees: [Real; 3]) -> Vec<Point3> {
    degrees
        .iter()
        .map(|d| {
            let t = d.to_radians();
            scene.body_to_world
                * (scene.object.com + nalgebra::Vector3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin()))
        })
        .collect()
}

struct Check {
    band_ok: bool,
    clearance: Real,
    limits: Real,
    j: Real,
}

fn recompute(scene: &Scene, q: &HandConfig, config: &RefineConfig) -> Check {
    let model = scene.model;
    let kin = Kinematics::new(model, q);
    let (lo, hi) = config.band(scene);
    let tips: Vec<_> = kin
        .planner_tip_centers(model)
        .iter()
        .map(|c| tip_contact(&scene.object.sdf, &scene.body_to_world, c))
        .collect();
    let band_ok = tips
        .iter()
        .all(|t| t.signed_distance >= lo - 1e-4 && t.signed_distance <= hi + 1e-4);
    let entries = scene
        .collider
        .evaluate(model, &kin, Some(&scene.object_collider), true);
    // A planner tip's pad may press into the object as deep as its sphere's band allows;
    // every other clearance, and every pad's against the table, must be ≥ 0.
    let is_pad = |c: &&dexgrasp::hand::collision::ShapeClearance| {
        c.obstacle == dexgrasp::hand::collision::Obstacle::Object
            && scene.collider.shapes[c.shape].pad_of.is_some()
    };
    let pads_ok = entries
        .iter()
        .filter(is_pad)
        .all(|c| c.distance >= lo - model.fingertips[0].radius - 1e-4);
    let others: Vec<_> = entries.iter().filter(|c| !is_pad(c)).cloned().collect();
    let selfs = scene
        .self_collision
        .evaluate(model, &scene.collider, &kin, Real::INFINITY);
    let self_clear = selfs
        .iter()
        .map(|c| c.distance)
        .fold(Real::INFINITY, Real::min);
    let clearance = min_clearance(&others).unwrap().distance.min(self_clear);
    let band_ok = band_ok && pads_ok;
    let contacts: Vec<_> = tips.iter().map(|t| t.contact).collect();
    let j = solve_wrench(
        &contacts,
        &scene.com_world,
        &WrenchConfig::refinement(scene.object_radius),
    )
    .unwrap()
    .j;
    Check {
        band_ok,
        clearance,
        limits: q.limit_violation(model).0,
        j,
    }
}

fn held_unchanged(model: &HandModel, q: &HandConfig) -> bool {
    model.held_joints.iter().all(|&(j, v)| q.joints[j] == v)
}

#[test]
fn spread_placements_certify_after_the_bilevel_step() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    for offset in [0.0, 40.0, 200.0] {
        let p = ring(&scene, [offset, offset + 120.0, offset + 240.0]);
        let out = refine(&scene, &p, &config, true).unwrap();
        let b = out.bilevel.as_ref().unwrap();
        let c = recompute(&scene, &b.config, &config);
        eprintln!(
            "offset {offset}: ik seed {} ok {} err {:.4} {:.2} ms ({} evals) | bilevel J {:.2e} conv {} {:.2} ms ({} it, {} evals) | recomputed band {} clr {:.4} lim {:.1e} J {:.2e}",
            out.ik.seed, out.ik.constraints_hold(), out.ik.position_error, 1e3 * out.ik.seconds(), out.ik.evaluations(),
            b.j, b.stats.converged, 1e3 * b.stats.seconds, b.stats.iterations, b.stats.evaluations,
            c.band_ok, c.clearance, c.limits, c.j
        );
        assert!(c.band_ok && c.clearance >= 0.0 && c.limits == 0.0 && c.j <= EPSILON);
        assert!(held_unchanged(&model, &b.config));
        let again = refine(&scene, &p, &config, true).unwrap();
        assert_eq!(again.config(), out.config());
    }
}

#[test]
fn one_sided_placement_does_not_reach_closure() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    let p = ring(&scene, [-30.0, 0.0, 30.0]);
    let out = refine(&scene, &p, &config, true).unwrap();
    let b = out.bilevel.unwrap();
    let c = recompute(&scene, &b.config, &config);
    eprintln!(
        "one-sided: J {:.3e} conv {} ({} evals)",
        c.j, b.stats.converged, b.stats.evaluations
    );
    assert!(!b.stats.converged);
    assert!(!(c.j <= EPSILON && c.band_ok && c.clearance >= 0.0));
}

#[test]
fn ik_alone_reaches_band_and_clearances_and_is_deterministic() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    for offset in [0.0, 90.0] {
        let p = ring(&scene, [offset, offset + 120.0, offset + 240.0]);
        let projected = project_placement(&scene, &p).unwrap();
        let ik = solve_ik(&scene, &projected, &config).unwrap();
        let c = recompute(&scene, &ik.config, &config);
        assert!(ik.constraints_hold());
        assert!(c.band_ok && c.clearance >= 0.0 && c.limits == 0.0);
        assert!(held_unchanged(&model, &ik.config));
        let again = solve_ik(&scene, &projected, &config).unwrap();
        assert_eq!(again.config, ik.config);
    }
}

#[test]
fn bad_placements_are_errors() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    let mut p = ring(&scene, [0.0, 120.0, 240.0]);
    p[1].x = Real::NAN;
    assert_eq!(
        refine(&scene, &p, &config, true).unwrap_err(),
        OptimisationError::NonFinitePlacement { index: 1 }
    );
    assert!(matches!(
        refine(&scene, &p[..2], &config, true),
        Err(OptimisationError::ContactCount {
            expected: 3,
            got: 2
        })
    ));
    let bad = RefineConfig {
        band_max_ratio: 0.5,
        ..config
    };
    assert!(refine(&scene, &ring(&scene, [0.0, 120.0, 240.0]), &bad, true).is_err());
}

#[test]
fn ik_reaches_the_targets_and_the_bilevel_step_certifies() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    let mut passes = 0;
    let mut reached = 0;
    let mut times = Vec::new();
    for offset in [0.0, 40.0, 90.0, 200.0, 300.0] {
        let p = ring(&scene, [offset, offset + 120.0, offset + 240.0]);
        let out = refine(&scene, &p, &config, true).unwrap();
        let b = out.bilevel.as_ref().unwrap();
        let c = recompute(&scene, &b.config, &config);
        let pass = c.band_ok && c.clearance >= 0.0 && c.limits == 0.0 && c.j <= EPSILON;
        times.push(1e3 * out.ik.seconds());
        let full = Kinematics::new(&model, &out.ik.config)
            .planner_tip_centers(&model)
            .iter()
            .zip(&out.ik.targets)
            .map(|(c, t)| (c - t).norm())
            .fold(0.0, Real::max);
        eprintln!(
            "offset {offset}: ik seed {} ok {} err {:.4} (3-D {full:.4}) {:.1} ms ({} evals) | J {:.2e} band {} clr {:.4} pass {pass}",
            out.ik.seed, out.ik.constraints_hold(), out.ik.position_error, 1e3 * out.ik.seconds(),
            out.ik.evaluations(), c.j, c.band_ok, c.clearance
        );
        // IK's own rule: every tip within 2 mm of its target in the tangent plane (the band
        // bounds the normal part, so in 3-D within 2 mm plus the band's half-width).
        assert!(out.ik.constraints_hold());
        assert!(out.ik.position_error <= config.ik_position_tolerance);
        let (lo, hi) = config.band(&scene);
        assert!(
            full <= config.ik_position_tolerance + 0.5 * (hi - lo),
            "{full}"
        );
        reached += usize::from(out.ik.position_error <= config.ik_position_tolerance);
        passes += usize::from(pass);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    eprintln!(
        "median IK {:.1} ms, {reached}/5 within tolerance, {passes}/5 certify",
        times[2]
    );
    assert!(passes >= 4);
}

/// The whole refinement then `certify` from the final configuration alone: a 120° mid-height
/// placement must certify, a one-sided placement must not.
#[test]
fn soup_can_ring_certifies_and_one_sided_placement_does_not() {
    let model = HandModel::allegro_right();
    let (object, upright) = upright_can();
    let scene = Scene::new(&model, &object, upright);
    let cfg = CertifyConfig::for_scene(&scene);

    let mut certified = 0;
    for offset in [40.0, 200.0] {
        let p = ring(&scene, [offset, offset + 120.0, offset + 240.0]);
        let out = refine(&scene, &p, &RefineConfig::default(), true).unwrap();
        let cert = certify(&scene, out.config(), &cfg).unwrap();
        assert!(cert.certified, "offset {offset}: {:?}", cert.failures);
        // Recomputed, not copied: the tips are in the band and the forces balance.
        let (lo, hi) = (cfg.d_min - cfg.band_tol, cfg.d_max + cfg.band_tol);
        assert!(cert
            .metrics
            .tip_signed_distances
            .iter()
            .all(|d| (lo..=hi).contains(d)));
        assert!(cert.metrics.wrench_residual <= 1e-7);
        assert!(cert.metrics.min_link_clearance >= -cfg.clearance_tol);
        certified += 1;
    }
    assert_eq!(certified, 2);

    let one_side = ring(&scene, [-30.0, 0.0, 30.0]);
    let out = refine(&scene, &one_side, &RefineConfig::default(), true).unwrap();
    let cert = certify(&scene, out.config(), &cfg).unwrap();
    assert!(!cert.certified);
    assert!(
        cert.failures
            .iter()
            .any(|f| f.to_string().starts_with("wrench: J")),
        "{:?}",
        cert.failures
    );
}

/// `ik_band: false` (the "CVAE only" ablation): the nearest collision-free IK to the targets,
/// no band hinges; the clearances still hold when recomputed from q alone, and the tips are
/// close to their targets in full (not only tangentially).
#[test]
fn ik_without_the_band_is_collision_free_and_near_the_targets() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig {
        ik_band: false,
        ..RefineConfig::default()
    };
    let p = ring(&scene, [40.0, 160.0, 280.0]);
    let out = refine(&scene, &p, &config, false).unwrap();
    assert!(out.bilevel.is_none());
    assert!(out.ik.constraints_hold());
    let c = recompute(&scene, &out.ik.config, &config);
    assert!(
        c.clearance >= config.clearance_margin - config.tolerance - 1e-3,
        "{}",
        c.clearance
    );
    let kin = Kinematics::new(&model, &out.ik.config);
    let full = kin
        .planner_tip_centers(&model)
        .iter()
        .zip(&out.ik.targets)
        .map(|(k, t)| (k - t).norm())
        .fold(0.0, Real::max);
    assert!((full - out.ik.position_error).abs() < 1e-12);
    assert!(full <= config.ik_position_tolerance, "{full}");
    assert!(out.ik.solves() > 0 && out.ik.evaluations() >= out.ik.solves());
}

/// The two cases on the real soup-can scan: three contacts 120° apart at mid-height
/// certify; three on one side do not (the wrench check fails).
#[test]
fn real_soup_can_scan_ring_certifies_and_one_side_does_not() {
    let ycb = common::ycb_dir();
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", Some(&ycb)).unwrap();
    let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
    let upright = poses
        .iter()
        .find(|p| p.facet_normal_body.y.abs() > 0.9)
        .unwrap();
    let scene = Scene::new(&model, &object, upright.body_to_world);
    let cfg = CertifyConfig::for_scene(&scene);
    let spread = ring(&scene, [40.0, 160.0, 280.0]);
    let out = refine(&scene, &spread, &RefineConfig::default(), true).unwrap();
    let cert = certify(&scene, out.config(), &cfg).unwrap();
    assert!(cert.certified, "{:?}", cert.failures);
    assert!(cert.metrics.wrench_residual <= EPSILON);

    // The tips held at their one-sided targets (IK alone, targets required). Left free, IK
    // and the bilevel step may carry a finger round to the far side of the can, to another
    // grasp that does certify.
    let one_side = ring(&scene, [-30.0, 0.0, 30.0]);
    let held = RefineConfig {
        ik_targets_required: true,
        ..RefineConfig::default()
    };
    let out = refine(&scene, &one_side, &held, false).unwrap();
    // Within 5 mm of targets 2 cm apart on the ring: still one-sided.
    assert!(out.ik.position_error <= 5e-3, "{}", out.ik.position_error);
    let cert = certify(&scene, out.config(), &cfg).unwrap();
    assert!(!cert.certified);
    assert!(
        cert.failures
            .iter()
            .any(|f| f.to_string().starts_with("wrench: J")),
        "{:?}",
        cert.failures
    );
}

/// `ik_accept_held` (the default): phase 2 stops at the first basin whose constraints hold,
/// however far its tips end from their targets. Without it IK goes on through the other
/// best-scored basins for one within `ik_position_tolerance`, and ends at least as close;
/// with `ik_targets_required` (gen_dataset) the flag is ignored.
#[test]
fn ik_accepts_the_first_held_basin_unless_told_to_seek_the_targets() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let placement = project_placement(&scene, &ring(&scene, [0.0, 130.0, 200.0])).unwrap();
    let held = RefineConfig::default();
    assert!(held.ik_accept_held);
    let first = solve_ik(&scene, &placement, &held).unwrap();
    assert!(first.constraints_hold() && !first.abandoned);
    assert!(
        first.position_error > held.ik_position_tolerance,
        "{}",
        first.position_error
    );
    let c = recompute(&scene, &first.config, &held);
    assert!(c.band_ok && c.clearance >= held.clearance_margin - held.tolerance - 1e-3);

    let seek = RefineConfig {
        ik_accept_held: false,
        ..RefineConfig::default()
    };
    let closest = solve_ik(&scene, &placement, &seek).unwrap();
    assert!(closest.constraints_hold());
    assert!(
        closest.position_error <= first.position_error,
        "{} against {}",
        closest.position_error,
        first.position_error
    );
    assert!(closest.solves() > first.solves());

    let required = |accept_held| RefineConfig {
        ik_targets_required: true,
        ik_accept_held: accept_held,
        ..RefineConfig::default()
    };
    let a = solve_ik(&scene, &placement, &required(true)).unwrap();
    let b = solve_ik(&scene, &placement, &required(false)).unwrap();
    assert_eq!(a.config.joints, b.config.joints);
    assert_eq!(a.position_error, b.position_error);
}

#[test]
fn a_warm_start_from_a_neighbouring_solution_reaches_a_moved_placement_cheaply() {
    let model = HandModel::allegro_right();
    let (object, pose) = upright_can();
    let scene = Scene::new(&model, &object, pose);
    let config = RefineConfig::default();
    let cold = solve_ik(
        &scene,
        &project_placement(&scene, &ring(&scene, [0.0, 120.0, 240.0])).unwrap(),
        &config,
    )
    .unwrap();
    assert!(cold.constraints_hold());
    // The index contact moved by 20° (1.4 cm on the 4 cm ring).
    let moved = project_placement(&scene, &ring(&scene, [0.0, 140.0, 240.0])).unwrap();
    let warm = reach_from(&scene, &moved, &config, &cold.config)
        .unwrap()
        .finish(&scene, &config)
        .unwrap();
    let c = recompute(&scene, &warm.config, &config);
    assert!(warm.constraints_hold(), "{warm:?}");
    assert!(warm.position_error <= config.ik_position_tolerance);
    assert!(c.band_ok && c.clearance >= 0.0 && c.limits == 0.0);
    assert!(held_unchanged(&model, &warm.config));
    // One seed instead of the wrist seeds: a fraction of a cold solve's evaluations.
    let from_cold = solve_ik(&scene, &moved, &config).unwrap();
    assert_eq!(warm.attempts.len(), 1);
    assert!(
        2 * warm.evaluations() < from_cold.evaluations(),
        "warm {} vs cold {}",
        warm.evaluations(),
        from_cold.evaluations()
    );
    // A seed for another hand is refused.
    let wrong = HandConfig {
        joints: vec![0.0; 3],
        ..cold.config.clone()
    };
    assert!(reach_from(&scene, &moved, &config, &wrong).is_err());
}

#[test]
fn a_placement_out_of_reach_is_given_up_after_its_best_basin() {
    // Thumb and fingers on the two ends of a 40 cm bar: wider than the hand's span.
    let model = HandModel::allegro_right();
    let bar = dexgrasp::geometry::primitives::box_mesh("bar", [0.2, 0.05, 0.05]);
    let object = Object::from_mesh("bar", bar, Iso3::identity(), 0.5);
    let scene = Scene::new(&model, &object, Iso3::translation(0.0, 0.0, 0.05));
    let placement = [
        Point3::new(-0.2, 0.0, 0.06),
        Point3::new(0.2, 0.01, 0.06),
        Point3::new(0.2, -0.01, 0.06),
    ];
    let projected = project_placement(&scene, &placement).unwrap();
    let config = RefineConfig {
        ik_abandon_distance: 0.025,
        ..RefineConfig::default()
    };
    let given_up = solve_ik(&scene, &projected, &config).unwrap();
    assert!(given_up.abandoned);
    assert!(given_up.position_error > config.ik_abandon_distance);
    // Phase 1 from every wrist seed, then one phase-2 solve: its tips end far beyond the
    // give-up distance with the hinges failing, so the weaker position weights are not tried.
    let seeds = wrist_seeds(&model, &given_up.targets).len();
    assert_eq!(given_up.solves(), seeds + 1);
    // Without the give-up, and seeking the closest basin rather than the first held one,
    // IK goes on through the other basins.
    let never = RefineConfig {
        ik_accept_held: false,
        ..RefineConfig::default()
    };
    assert_eq!(never.ik_abandon_distance, 0.0);
    let full = solve_ik(&scene, &projected, &never).unwrap();
    assert!(!full.abandoned);
    assert!(full.position_error > config.ik_abandon_distance);
    assert!(
        full.solves() > given_up.solves(),
        "{} solves against {}",
        full.solves(),
        given_up.solves()
    );
    // Within reach, nothing is given up.
    let (can, pose) = upright_can();
    let scene = Scene::new(&model, &can, pose);
    let ring = project_placement(&scene, &ring(&scene, [0.0, 120.0, 240.0])).unwrap();
    assert!(!solve_ik(&scene, &ring, &config).unwrap().abandoned);
}
