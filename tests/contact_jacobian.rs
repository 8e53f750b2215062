//! The analytic ∂p/∂K and ∂n̂/∂K of fingertip contacts (local geometry of the closest
//! feature) against central differences, on a box, a sphere mesh and the real mustard scan,
//! in a rotated and translated object frame.

mod common;

use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::primitives::{box_mesh, sphere_mesh};
use dexgrasp::geometry::sample::sample_area_weighted;
use dexgrasp::geometry::sdf::{ClosestFeature, ObjectSdf};
use dexgrasp::math::{Iso3, Mat3, Point3, Real, UnitQuat, Vec3};
use dexgrasp::wrench::contact::tip_contact;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Finite-difference step, metres.
const H: Real = 1e-5;

fn pose() -> Iso3 {
    Iso3::from_parts(
        Vec3::new(0.2, -0.1, 0.4).into(),
        UnitQuat::from_scaled_axis(Vec3::new(0.5, -0.3, 0.9)),
    )
}

/// Central differences of the world contact point and normal with step `h`.
fn central(sdf: &ObjectSdf, pose: &Iso3, k: &Point3, h: Real) -> (Mat3, Mat3) {
    let (mut dp, mut dn) = (Mat3::zeros(), Mat3::zeros());
    for i in 0..3 {
        let e = Vec3::ith(i, h);
        let (a, b) = (
            tip_contact(sdf, pose, &(k + e)),
            tip_contact(sdf, pose, &(k - e)),
        );
        dp.set_column(i, &((a.contact.point - b.contact.point) / (2.0 * h)));
        dn.set_column(i, &((a.contact.normal - b.contact.normal) / (2.0 * h)));
    }
    (dp, dn)
}

#[derive(Debug, Default)]
struct Tally {
    checked: usize,
    skipped: usize,
    failed: Vec<String>,
}

impl Tally {
    /// Compares at world tip centre `k`, unless the differences at `h` and `h/2` disagree
    /// (a feature switch within the stencil: legitimately non-smooth).
    fn check(&mut self, sdf: &ObjectSdf, pose: &Iso3, k: &Point3) {
        let (p1, n1) = central(sdf, pose, k, H);
        let (p2, n2) = central(sdf, pose, k, 0.5 * H);
        let c = tip_contact(sdf, pose, k);
        let scale = 1.0 + c.dnormal_dtip.norm();
        if (p1 - p2).norm() > 1e-6 || (n1 - n2).norm() > 1e-6 * scale {
            self.skipped += 1;
            return;
        }
        self.checked += 1;
        let ep = (c.dpoint_dtip - p2).norm();
        let en = (c.dnormal_dtip - n2).norm();
        if ep > 1e-6 || en > 1e-6 * scale {
            self.failed.push(format!(
                "at {k:?}: d = {:.4}, |Δ∂p| = {ep:.2e}, |Δ∂n| = {en:.2e} (|∂n| = {:.1})",
                c.signed_distance,
                c.dnormal_dtip.norm()
            ));
        }
    }

    fn assert_all_agree(&self, at_least: usize) {
        assert!(
            self.failed.is_empty(),
            "{} failures: {:#?}",
            self.failed.len(),
            self.failed
        );
        assert!(self.checked >= at_least, "only {self:?} checked");
    }
}

/// The feature of the closest point of a body-frame query.
fn feature(sdf: &ObjectSdf, p: &Point3) -> ClosestFeature {
    sdf.query_with_jacobian(p).feature
}

#[test]
fn box_face_edge_vertex_inside_and_outside() {
    let sdf = ObjectSdf::new(&box_mesh("box", [0.05, 0.04, 0.03]));
    let pose = pose();
    let cases = [
        (Point3::new(0.06, 0.013, 0.007), ClosestFeature::Face, 0.01),
        (
            Point3::new(0.045, 0.013, 0.007),
            ClosestFeature::Face,
            -0.005,
        ),
        (
            Point3::new(-0.011, -0.047, 0.01),
            ClosestFeature::Face,
            0.007,
        ),
        (
            Point3::new(0.057, 0.048, 0.004),
            ClosestFeature::Edge,
            0.0106,
        ),
        (
            Point3::new(0.012, -0.046, -0.038),
            ClosestFeature::Edge,
            0.01,
        ),
        (
            Point3::new(0.056, 0.047, 0.037),
            ClosestFeature::Vertex,
            0.0122,
        ),
        (
            Point3::new(-0.058, -0.045, -0.036),
            ClosestFeature::Vertex,
            0.0111,
        ),
    ];
    let mut tally = Tally::default();
    for (p, want, d) in cases {
        assert_eq!(feature(&sdf, &p), want, "at {p:?}");
        let c = tip_contact(&sdf, &pose, &(pose * p));
        assert!(
            (c.signed_distance - d).abs() < 1e-3,
            "{p:?}: {}",
            c.signed_distance
        );
        tally.check(&sdf, &pose, &(pose * p));
    }
    tally.assert_all_agree(cases.len());
}

#[test]
fn box_face_jacobians_are_the_tangent_projector() {
    let sdf = ObjectSdf::new(&box_mesh("box", [0.05, 0.04, 0.03]));
    let j = sdf.query_with_jacobian(&Point3::new(0.01, 0.01, 0.04));
    let n = Vec3::z();
    assert_eq!(j.feature, ClosestFeature::Face);
    assert!((j.dclosest - (Mat3::identity() - n * n.transpose())).norm() < 1e-12);
    assert_eq!(j.dnormal, Mat3::zeros());
    // Edge x = 0.05, y = 0.04: ∂c/∂p = ẑẑᵀ, ∂n̂/∂p = (I − ẑẑᵀ − n̂n̂ᵀ)/d.
    let p = Point3::new(0.053, 0.044, 0.0);
    let j = sdf.query_with_jacobian(&p);
    assert_eq!(j.feature, ClosestFeature::Edge);
    assert!((j.dclosest - n * n.transpose()).norm() < 1e-12);
    let nn = Vec3::new(0.6, 0.8, 0.0);
    let want = (Mat3::identity() - n * n.transpose() - nn * nn.transpose()) / 0.005;
    assert!((j.dnormal - want).norm() < 1e-9 * want.norm());
}

#[test]
fn sphere_mesh_random_offsets() {
    let sdf = ObjectSdf::new(&sphere_mesh("ball", 0.05, 32));
    let pose = pose();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut tally = Tally::default();
    let mut seen = [0usize; 3];
    let n = 300;
    for i in 0..n {
        let dir = Vec3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        )
        .normalize();
        let off: Real = rng.random_range(0.005..0.010);
        let r = if i % 2 == 0 { 0.05 + off } else { 0.05 - off };
        let p = Point3::from(dir * r);
        seen[feature(&sdf, &p) as usize] += 1;
        tally.check(&sdf, &pose, &(pose * p));
    }
    assert!(seen.iter().all(|&s| s > 0), "features seen {seen:?}");
    tally.assert_all_agree(n * 9 / 10);
}

#[test]
fn mustard_scan_offsets_along_normals() -> dexgrasp::Result<()> {
    let mesh = catalogue::find("006_mustard_bottle")?.load_scan(&common::ycb_dir())?;
    let sdf = ObjectSdf::new(&mesh);
    let pose = pose();
    let samples = sample_area_weighted(&mesh, 300, 5).expect("scan has area");
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut tally = Tally::default();
    let mut seen = [0usize; 3];
    for (i, s) in samples.iter().enumerate() {
        let off: Real = rng.random_range(0.005..0.010);
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        let p = s.point + s.normal * (sign * off);
        seen[feature(&sdf, &p) as usize] += 1;
        tally.check(&sdf, &pose, &(pose * p));
    }
    eprintln!("mustard: {tally:?}, features (face, edge, vertex) {seen:?}");
    assert!(seen.iter().all(|&s| s > 0), "features seen {seen:?}");
    tally.assert_all_agree(samples.len() * 9 / 10);
    Ok(())
}

#[test]
fn bad_queries_give_nan_not_panics() {
    let sdf = ObjectSdf::new(&box_mesh("box", [0.05, 0.04, 0.03]));
    let j = sdf.query_with_jacobian(&Point3::new(Real::NAN, 0.0, 0.0));
    assert!(j.query.distance.is_nan() && j.dclosest[0].is_nan());
    let empty = ObjectSdf::new(&dexgrasp::geometry::Mesh::new("empty", vec![], vec![]));
    let j = empty.query_with_jacobian(&Point3::origin());
    assert_eq!(j.query.distance, Real::INFINITY);
    assert!(j.dnormal[0].is_nan());
    let c = tip_contact(&sdf, &pose(), &Point3::new(0.0, Real::INFINITY, 0.0));
    assert!(c.dpoint_dtip[0].is_nan());
}
