//! Signed distance against closed forms (box, sphere) and on the six real YCB scans, where
//! the independent reference for the sign is the exact generalized winding number.

mod common;

use dexgrasp::geometry::primitives::{box_mesh, sphere_mesh};
use dexgrasp::geometry::sample::sample_area_weighted;
use dexgrasp::geometry::sdf::{ObjectSdf, SignSource};
use dexgrasp::geometry::topology::{edge_faces, weld_map};
use dexgrasp::math::{Point3, Real, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Closed-form signed distance and gradient of an origin-centred box.
fn box_sdf(h: Vec3, p: &Point3) -> (Real, Option<Vec3>) {
    let q = p.coords.abs() - h;
    let outside = q.map(|x| x.max(0.0));
    if outside.norm() > 0.0 {
        let n = outside.component_mul(&p.coords.map(|x| x.signum())) / outside.norm();
        return (outside.norm(), Some(n));
    }
    let (axis, &m) = q
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let mut sorted: Vec<Real> = q.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    // On the interior medial planes the gradient is undefined.
    let n = (sorted[0] - sorted[1] > 1e-6).then(|| {
        let mut n = Vec3::zeros();
        n[axis] = p.coords[axis].signum();
        n
    });
    (m, n)
}

#[test]
fn box_matches_closed_form_inside_and_outside() {
    let h = Vec3::new(0.03, 0.05, 0.08);
    let sdf = ObjectSdf::new(&box_mesh("box", [h.x, h.y, h.z]));
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..20_000 {
        let p = Point3::new(
            rng.random_range(-0.12..0.12),
            rng.random_range(-0.12..0.12),
            rng.random_range(-0.15..0.15),
        );
        let (d, n) = box_sdf(h, &p);
        let q = sdf.query(&p);
        assert!((q.distance - d).abs() < 1e-12, "{p}: {} vs {d}", q.distance);
        assert!(((p - q.closest).norm() - d.abs()).abs() < 1e-12);
        assert!((q.normal.norm() - 1.0).abs() < 1e-12);
        if let Some(n) = n {
            assert!((q.normal - n).norm() < 1e-9, "{p}: {} vs {n}", q.normal);
        }
        if d < 0.0 {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    assert!(inside > 1000 && outside > 1000, "{inside} {outside}");
}

#[test]
fn box_surface_points_get_the_face_normal() {
    let sdf = ObjectSdf::new(&box_mesh("box", [0.1, 0.2, 0.3]));
    let q = sdf.query(&Point3::new(0.1, 0.05, -0.1));
    assert!(q.distance.abs() < 1e-15);
    assert!((q.normal - Vec3::x()).norm() < 1e-12, "{}", q.normal);
    // On the face diagonal (an edge of the triangulation) the edge pseudo-normal is flat.
    let q = sdf.query(&Point3::new(0.0, 0.0, 0.3));
    assert!((q.normal - Vec3::z()).norm() < 1e-12, "{}", q.normal);
    // At a corner: the vertex pseudo-normal points diagonally out.
    let q = sdf.query(&Point3::new(0.1, 0.2, 0.3));
    assert!(
        q.normal.x > 0.0 && q.normal.y > 0.0 && q.normal.z > 0.0,
        "{}",
        q.normal
    );
}

#[test]
fn sphere_matches_closed_form() {
    let r = 0.05;
    let sdf = ObjectSdf::new(&sphere_mesh("sphere", r, 128));
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..5000 {
        let dir = Vec3::new(
            rng.random::<Real>() - 0.5,
            rng.random::<Real>() - 0.5,
            rng.random::<Real>() - 0.5,
        );
        if dir.norm() < 1e-3 {
            continue;
        }
        let dir = dir.normalize();
        let rho = rng.random_range(0.01..0.1);
        let p = Point3::from(dir * rho);
        let q = sdf.query(&p);
        // A 128-segment UV sphere lies within r·(π/64)²/2 ≈ 6e-5 m of the true sphere.
        assert!(
            (q.distance - (rho - r)).abs() < 8e-5,
            "ρ={rho}: {}",
            q.distance
        );
        if (rho - r).abs() > 5e-3 {
            // The gradient of d points radially out, inside and outside.
            assert!(q.normal.dot(&dir) > 0.99, "ρ={rho}: {} vs {dir}", q.normal);
        }
    }
}

#[test]
fn nan_query_gives_nan() {
    let sdf = ObjectSdf::new(&box_mesh("box", [0.1, 0.1, 0.1]));
    assert!(sdf
        .signed_distance(&Point3::new(0.0, Real::NAN, 0.0))
        .is_nan());
}

/// `+1` outside, `−1` inside by the winding number.
fn winding_sign(sdf: &ObjectSdf, p: &Point3) -> Real {
    if sdf.winding_number(p) > 0.5 {
        -1.0
    } else {
        1.0
    }
}

/// Checks one real scan and prints a summary line.
fn check_scan(name: &str) {
    check_mesh(common::ycb_scan(name));
}

fn check_mesh(mesh: dexgrasp::geometry::Mesh) {
    let name = mesh.source.clone();
    let name = name.as_str();
    let sdf = ObjectSdf::new(&mesh);
    let defects = sdf.defects();
    let samples = sample_area_weighted(&mesh, 150, 42).expect("scan has area");
    let (lo, hi) = mesh.aabb().expect("scan has vertices");

    // Offsets along the face normal at surface samples.
    let mut winding_mismatch = 0;
    let mut fallback = 0;
    let mut total = 0;
    let mut near_ok = 0;
    let mut grad_checked = 0;
    let mut grad_ok = 0;
    let mut wrong_side = [0usize; 3];
    let mut clear_wrong_side = 0;
    for s in &samples {
        for (k, delta) in [1e-3, 3e-3, 10e-3].into_iter().enumerate() {
            for side in [1.0, -1.0] {
                let p = s.point + s.normal * (side * delta);
                let (q, src) = sdf.query_traced(&p);
                total += 1;
                fallback += (src == SignSource::WindingNumber) as usize;
                assert!(
                    (q.normal.norm() - 1.0).abs() < 1e-9,
                    "{name}: non-unit normal at {p}"
                );
                // The sample itself is on the surface, so |d| ≤ δ.
                assert!(
                    q.distance.abs() <= delta + 1e-9,
                    "{name}: |{}| > {delta}",
                    q.distance
                );
                let wsign = winding_sign(&sdf, &p);
                if q.distance.signum() != wsign && q.distance.abs() > 1e-4 {
                    winding_mismatch += 1;
                }
                if q.distance.signum() != side {
                    wrong_side[k] += 1;
                    if q.distance.abs() >= 0.9 * delta {
                        clear_wrong_side += 1;
                    }
                }
                if q.distance.abs() >= 0.5 * delta {
                    near_ok += 1;
                }
                if q.distance.abs() > 5e-4 {
                    grad_checked += 1;
                    let h = 1e-6;
                    let g = Vec3::from_fn(|i, _| {
                        let mut e = Vec3::zeros();
                        e[i] = h;
                        (sdf.signed_distance(&(p + e)) - sdf.signed_distance(&(p - e))) / (2.0 * h)
                    });
                    grad_ok += ((g - q.normal).norm() < 1e-3) as usize;
                }
            }
        }
    }

    // Uniform points in the bounding box grown by 1 cm.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let pad = Vec3::repeat(0.01);
    let (blo, bhi) = (lo - pad, hi + pad);
    let mut box_mismatch = 0;
    let mut box_inside = 0;
    let n_box = 300;
    let exact = sdf.mesh().expect("a mesh's field");
    let mut fast_error: Real = 0.0;
    for _ in 0..n_box {
        let p = Point3::from(Vec3::from_fn(|i, _| rng.random_range(blo[i]..bhi[i])));
        let d = sdf.signed_distance(&p);
        let w = winding_sign(&sdf, &p);
        fast_error =
            fast_error.max((exact.fast_winding_number(&p) - exact.winding_number(&p)).abs());
        box_inside += (d < 0.0) as usize;
        if d.signum() != w && d.abs() > 1e-4 {
            box_mismatch += 1;
        }
    }

    // Around every welded edge that is not shared by exactly two faces in opposite directions,
    // or whose two faces fold back over each other (unit normals at a dot below −0.9).
    let weld = weld_map(&mesh);
    let mut defect_points = 0;
    let mut defect_mismatch = 0;
    let mut defect_fallback = 0;
    let (mut topological_edges, mut topological_fallback) = (0, 0);
    let unit = |f: u32| mesh.face_cross(f as usize).try_normalize(1e-300);
    for ((a, b), uses) in edge_faces(&mesh, &weld) {
        let folded = match uses[..] {
            [(f0, _), (f1, _)] => unit(f0)
                .zip(unit(f1))
                .is_some_and(|(n0, n1)| n0.dot(&n1) < -0.9),
            _ => false,
        };
        let manifold = uses.len() == 2 && uses[0].1 != uses[1].1;
        if manifold && !folded {
            continue;
        }
        topological_edges += usize::from(!manifold);
        let mid = Point3::from(
            (mesh.vertices[a as usize].coords + mesh.vertices[b as usize].coords) / 2.0,
        );
        let n: Vec3 = uses.iter().map(|&(f, _)| mesh.face_cross(f as usize)).sum();
        let Some(n) = n.try_normalize(1e-30) else {
            continue;
        };
        for off in [-3e-3, -1e-3, -3e-4, 3e-4, 1e-3, 3e-3] {
            let p = mid + n * off;
            let (q, src) = sdf.query_traced(&p);
            let d = q.distance;
            defect_points += 1;
            defect_fallback += (src == SignSource::WindingNumber) as usize;
            topological_fallback += usize::from(!manifold && src == SignSource::WindingNumber);
            if d.signum() != winding_sign(&sdf, &p) && d.abs() > 1e-4 {
                defect_mismatch += 1;
            }
        }
    }

    println!(
        "{name}: defects {defects:?}; offsets {total} (winding fallback {fallback}), sign vs winding \
         mismatches {winding_mismatch}, wrong side at 1/3/10 mm {wrong_side:?} \
         (with |d| ≥ 0.9δ: {clear_wrong_side}), |d| ≥ δ/2 {near_ok}, \
         gradient ok {grad_ok}/{grad_checked}; bbox {n_box} ({box_inside} inside) mismatches \
         {box_mismatch}; defect-edge points {defect_points} (winding fallback {defect_fallback}) mismatches {defect_mismatch}"
    );
    assert_eq!(
        winding_mismatch, 0,
        "{name}: sign disagrees with the winding number"
    );
    assert_eq!(
        box_mismatch, 0,
        "{name}: bbox sign disagrees with the winding number"
    );
    assert_eq!(
        defect_mismatch, 0,
        "{name}: sign near defects disagrees with the winding number"
    );
    // Where the offset point is still 0.9δ from the surface, the segment back to the sample has
    // not crossed it: the side is certain. Closer than that, thin parts (the can rims are about
    // 1 mm thick) legitimately put the point through to the other side.
    assert_eq!(
        clear_wrong_side, 0,
        "{name}: a clear offset is on the wrong side"
    );
    let per = 2 * samples.len();
    let limits = [50, 12, 8];
    for (k, mm) in [1, 3, 10].into_iter().enumerate() {
        assert!(
            wrong_side[k] * limits[k] <= per,
            "{name}: {mm} mm offsets on the wrong side: {}",
            wrong_side[k]
        );
    }
    assert!(
        near_ok * 10 >= total * 9,
        "{name}: |d| far below the offset: {near_ok}/{total}"
    );
    assert!(
        grad_ok * 100 >= grad_checked * 97,
        "{name}: gradient {grad_ok}/{grad_checked}"
    );
    assert!(box_inside > 0, "{name}: no bbox point inside");
    // The sign fallback's tree against the exact sum (module docs of `sdf::winding`).
    assert!(
        fast_error < 0.02,
        "{name}: fast winding number off by {fast_error}"
    );
    // Folds distrust their own features alone, which the probes may miss.
    assert_eq!(
        topological_fallback > 0,
        topological_edges > 0,
        "{name}: the winding-number fallback runs exactly where there are defects"
    );
    assert!(defect_fallback <= defect_points && topological_edges <= defects.edges);
}

#[test]
fn scan_003_cracker_box() {
    check_scan("003_cracker_box");
}

#[test]
fn scan_004_sugar_box() {
    check_scan("004_sugar_box");
}

#[test]
fn scan_005_tomato_soup_can() {
    check_scan("005_tomato_soup_can");
}

#[test]
fn scan_006_mustard_bottle() {
    check_scan("006_mustard_bottle");
}

#[test]
fn scan_009_gelatin_box() {
    check_scan("009_gelatin_box");
}

#[test]
fn scan_010_potted_meat_can() {
    check_scan("010_potted_meat_can");
}

/// Regression: read at f32 precision (tobj's default), the mustard scan gains a four-face
/// edge whose neighbouring face once gave a point 0.3 mm off it the wrong sign.
#[test]
fn scan_006_mustard_bottle_rounded_to_f32() {
    let mut mesh = common::ycb_scan("006_mustard_bottle");
    for v in &mut mesh.vertices {
        *v = v.map(|x| x as f32 as f64);
    }
    check_mesh(mesh);
}

#[test]
fn every_scan_is_covered() {
    assert_eq!(common::YCB_NAMES.len(), 6);
    for name in common::YCB_NAMES {
        assert!(
            common::ycb_dir()
                .join(format!("{name}_textured.obj"))
                .is_file(),
            "{name}"
        );
    }
}

/// The shadow mesh of a single view holds slivers folded back over their neighbours where its
/// front meets its walls (face normals at −0.999 across an edge). Their edges' pseudo-normals,
/// the direction of a near-cancelling sum, gave points up to 46 mm off this view the inside
/// sign, and IK on it failed every one of 704 placements; folded edges now take the winding
/// number's sign. The cloud is what `camera::render` saw of a 10 × 7 × 6 cm ellipsoid (an
/// icosphere of 1,280 faces lying on its 6 cm axis) from elevation 45° and azimuth 90° at
/// 0.5 m (seed 7), coordinates rounded to 10 µm, without normals, as a depth camera gives it.
#[test]
fn a_views_folded_slivers_take_the_winding_numbers_sign() {
    use dexgrasp::geometry::cloud::load_cloud;
    use dexgrasp::geometry::object::Object;
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ellipsoid_view.xyz");
    let cloud = load_cloud(&path, 1.0).unwrap();
    let view = Object::from_view(
        "ellipsoid view",
        cloud,
        None,
        None,
        Default::default(),
        &Default::default(),
    )
    .unwrap();
    let observed = view.observed.as_ref().expect("read as one camera view");
    // Normals estimated from the points: the looser bound on their mean's turn.
    assert!(observed.turn_limit.to_degrees() > 12.0 + 1.0);
    assert!(view.sdf.defects().edges > 0, "the folds are flagged");
    let (lo, hi) = view.mesh.aabb().unwrap();
    let steps = 30;
    let at =
        |a: Real, b: Real, s: usize| a - 0.02 + (b - a + 0.04) * s as Real / (steps - 1) as Real;
    let mut wrong = Vec::new();
    for i in 0..steps {
        for j in 0..steps {
            for k in 0..steps {
                let p = Point3::new(
                    at(lo.x, hi.x, i),
                    at(lo.y, hi.y, j),
                    at(lo.z, hi.z, k).max(0.0),
                );
                let d = view.sdf.signed_distance(&p);
                let exact = view.sdf.mesh().unwrap();
                let fast = exact.fast_winding_number(&p);
                assert!(
                    (fast - exact.winding_number(&p)).abs() < 0.02,
                    "fast winding number at {p}"
                );
                if d.abs() > 1e-6 && d.signum() != winding_sign(&view.sdf, &p) {
                    wrong.push((p, d));
                }
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "{} of {} signs differ from the winding number's: {:?}",
        wrong.len(),
        steps * steps * steps,
        &wrong[..wrong.len().min(4)]
    );
}
