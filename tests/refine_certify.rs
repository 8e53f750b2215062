//! The whole refinement (projection → IK → bilevel) followed by `certify` from the final
//! configuration alone, on the upright soup can: a 120° mid-height placement must certify,
//! a one-sided placement must not.

use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::optimisation::{refine, RefineConfig};

fn placement(scene: &Scene, degrees: [Real; 3]) -> Vec<Point3> {
    degrees
        .iter()
        .map(|d| {
            let t = d.to_radians();
            scene.body_to_world
                * (scene.object.com + Vec3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin()))
        })
        .collect()
}

#[test]
fn soup_can_ring_certifies_and_one_sided_placement_does_not() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
    let upright = poses
        .iter()
        .find(|p| p.facet_normal_body.y.abs() > 0.99)
        .unwrap();
    let scene = Scene::new(&model, &object, upright.body_to_world);
    let cfg = CertifyConfig::for_scene(&scene);

    let mut certified = 0;
    for offset in [40.0, 200.0] {
        let p = placement(&scene, [offset, offset + 120.0, offset + 240.0]);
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

    let one_side = placement(&scene, [-30.0, 0.0, 30.0]);
    let out = refine(&scene, &one_side, &RefineConfig::default(), true).unwrap();
    let cert = certify(&scene, out.config(), &cfg).unwrap();
    assert!(!cert.certified);
    assert!(
        cert.failures.iter().any(|f| f.starts_with("wrench: J")),
        "{:?}",
        cert.failures
    );
}
