//! Surface sampling: determinism, on-surface and outward, area proportionality, Poisson-disk
//! spacing and coverage.

mod common;

use dexgrasp::geometry::primitives::{box_mesh, cylinder_mesh};
use dexgrasp::geometry::sample::{
    sample_area_weighted, sample_poisson_count, sample_poisson_disk, SurfaceSample,
};
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::math::{Point3, Real};

fn min_pairwise(s: &[SurfaceSample]) -> Real {
    let mut best = Real::INFINITY;
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            best = best.min((s[i].point - s[j].point).norm());
        }
    }
    best
}

fn nearest(s: &[SurfaceSample], p: &Point3) -> Real {
    s.iter()
        .map(|s| (s.point - p).norm())
        .fold(Real::INFINITY, Real::min)
}

#[test]
fn same_seed_same_output_different_seed_different() {
    let m = box_mesh("box", [0.02, 0.03, 0.05]);
    assert_eq!(
        sample_area_weighted(&m, 500, 9).unwrap(),
        sample_area_weighted(&m, 500, 9).unwrap()
    );
    assert_ne!(
        sample_area_weighted(&m, 500, 9).unwrap(),
        sample_area_weighted(&m, 500, 10).unwrap()
    );
    let a = sample_poisson_disk(&m, 0.008, None, 1).unwrap();
    assert_eq!(a, sample_poisson_disk(&m, 0.008, None, 1).unwrap());
    assert_ne!(a, sample_poisson_disk(&m, 0.008, None, 2).unwrap());
    let c = sample_poisson_count(&m, 200, 4).unwrap();
    assert_eq!(c, sample_poisson_count(&m, 200, 4).unwrap());
    assert_ne!(c, sample_poisson_count(&m, 200, 5).unwrap());
}

#[test]
fn area_weighted_samples_lie_on_the_surface_with_outward_normals() {
    let shapes = [
        box_mesh("box", [0.02, 0.03, 0.05]),
        cylinder_mesh("cyl", 0.03, 0.1, 48),
        common::ycb_scan("006_mustard_bottle"),
    ];
    for m in &shapes {
        let sdf = ObjectSdf::new(m);
        let samples = sample_area_weighted(m, 400, 3).unwrap();
        let mut outward = 0;
        let mut aligned = 0;
        for s in &samples {
            assert!((s.normal.norm() - 1.0).abs() < 1e-12);
            let n = m.face_cross(s.face as usize).normalize();
            assert!(
                (s.normal - n).norm() < 1e-12,
                "{}: normal is not the face's",
                m.source
            );
            let q = sdf.query(&s.point);
            assert!(
                q.distance.abs() < 1e-12,
                "{}: sample off the surface by {}",
                m.source,
                q.distance
            );
            outward += (sdf.signed_distance(&(s.point + s.normal * 2e-4)) > 0.0) as usize;
            aligned += (q.normal.dot(&s.normal) > 0.99) as usize;
        }
        // A 0.2 mm step along the normal leaves the solid except through parts thinner than that.
        assert!(
            outward * 100 >= samples.len() * 99,
            "{}: {outward}/{}",
            m.source,
            samples.len()
        );
        // On a face interior the SDF normal is that face's normal.
        assert!(
            aligned * 100 >= samples.len() * 99,
            "{}: {aligned}/{}",
            m.source,
            samples.len()
        );
    }
}

#[test]
fn per_face_counts_follow_area() {
    // Six distinct face areas on one box; each quad is two equal triangles.
    let m = box_mesh("box", [0.01, 0.02, 0.04]);
    let n = 60_000;
    let samples = sample_area_weighted(&m, n, 17).unwrap();
    let mut counts = vec![0usize; m.faces.len()];
    samples.iter().for_each(|s| counts[s.face as usize] += 1);
    let area = m.area();
    let chi2: Real = (0..m.faces.len())
        .map(|f| {
            let expected = n as Real * 0.5 * m.face_cross(f).norm() / area;
            (counts[f] as Real - expected).powi(2) / expected
        })
        .sum();
    // 11 degrees of freedom: P(χ² > 35) ≈ 2.5e-4.
    assert!(chi2 < 35.0, "χ² = {chi2}, counts {counts:?}");
}

#[test]
fn poisson_disk_keeps_its_spacing_and_covers_the_box() {
    let m = box_mesh("box", [0.02, 0.03, 0.05]);
    let r = 0.006;
    let s = sample_poisson_disk(&m, r, None, 8).unwrap();
    assert!(s.len() > 50, "{}", s.len());
    assert!(min_pairwise(&s) >= r, "{}", min_pairwise(&s));
    for v in &m.vertices {
        assert!(nearest(&s, v) <= 2.0 * r, "corner {v} uncovered");
    }
    let probe = sample_area_weighted(&m, 2000, 99).unwrap();
    let worst = probe
        .iter()
        .map(|p| nearest(&s, &p.point))
        .fold(0.0, Real::max);
    assert!(worst <= 2.0 * r, "gap {worst}");
    // Every sample on the surface with its face normal.
    let sdf = ObjectSdf::new(&m);
    assert!(s
        .iter()
        .all(|s| sdf.signed_distance(&s.point).abs() < 1e-12));

    let capped = sample_poisson_disk(&m, r, Some(20), 8).unwrap();
    assert_eq!(capped.len(), 20);
    assert_eq!(capped[..], s[..20]);
}

#[test]
fn poisson_disk_on_a_real_scan() {
    let m = common::ycb_scan("005_tomato_soup_can");
    let r = 0.01;
    let s = sample_poisson_disk(&m, r, None, 1).unwrap();
    assert!(min_pairwise(&s) >= r);
    // A maximal set packs about 0.5–1.2 points per r² of area.
    let density = s.len() as Real * r * r / m.area();
    assert!(
        (0.4..1.2).contains(&density),
        "{} points, density {density}",
        s.len()
    );
}

#[test]
fn poisson_count_hits_the_count_and_spreads_better_than_iid() {
    let m = box_mesh("box", [0.02, 0.03, 0.05]);
    let n = 300;
    let s = sample_poisson_count(&m, n, 2).unwrap();
    assert_eq!(s.len(), n);
    let iid = sample_area_weighted(&m, n, 2).unwrap();
    let r_max = (m.area() / (2.0 * 3f64.sqrt() * n as Real)).sqrt();
    let mp = min_pairwise(&s);
    assert!(mp > 0.3 * r_max, "min spacing {mp} vs r_max {r_max}");
    assert!(mp > 3.0 * min_pairwise(&iid));
    let probe = sample_area_weighted(&m, 2000, 98).unwrap();
    let gap = |set: &[SurfaceSample]| {
        probe
            .iter()
            .map(|p| nearest(set, &p.point))
            .fold(0.0, Real::max)
    };
    assert!(gap(&s) < gap(&iid), "{} vs {}", gap(&s), gap(&iid));
    assert!(gap(&s) < 2.0 * r_max);
    let sdf = ObjectSdf::new(&m);
    let off = |s: &SurfaceSample| sdf.signed_distance(&(s.point + s.normal * 1e-4)) > 0.0;
    assert!(s.iter().all(off));
}
