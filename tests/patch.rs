//! Stable contact normals on the real YCB scans: the cracker box's face centres and the soup
//! can's side are stable at the default 4 mm / 20°, the box's edges and the can's rims are not.

mod common;

use common::{ycb_dir, ycb_scan};
use dexgrasp::geometry::catalogue;
use dexgrasp::geometry::patch::{patch_normal, PatchConfig};
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::math::{Point3, Real, Vec3};

/// Variation (degrees) and normal at the surface point closest to `p`.
fn at_closest(sdf: &ObjectSdf, p: &Point3, cfg: &PatchConfig) -> (Real, Vec3, bool) {
    let c = sdf.query(p).closest;
    let got = patch_normal(sdf, &c, cfg.radius).unwrap_or_else(|e| panic!("{e}"));
    (got.variation.to_degrees(), got.normal, got.is_stable(cfg))
}

#[test]
fn cracker_box_faces_are_stable_and_edges_are_not() {
    let entry = catalogue::find("003_cracker_box").expect("catalogue entry");
    let mesh = entry.load_scan(&ycb_dir()).expect("scan");
    let sdf = ObjectSdf::new(&mesh);
    let cfg = PatchConfig::default();
    let (lo, hi) = mesh.aabb().expect("vertices");
    let mid = Point3::from((lo.coords + hi.coords) / 2.0);
    let half = (hi - lo) / 2.0;
    // The six face centres of the bounding box, 1 cm outside, projected onto the scan.
    let mut faces = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let mut p = mid;
            p[axis] += sign * (half[axis] + 0.01);
            let (v, n, stable) = at_closest(&sdf, &p, &cfg);
            let mut out = Vec3::zeros();
            out[axis] = sign;
            // The face normal is the box's axis up to the scan's tilt and bulge.
            assert!(
                n.angle(&out).to_degrees() < 10.0,
                "axis {axis}{sign}: {n:?}"
            );
            assert!(stable, "face axis {axis} sign {sign}: {v:.1}°");
            faces.push(v);
        }
    }
    // The twelve edge midpoints, 1 cm out along both faces' normals.
    let mut edges = Vec::new();
    for axis in 0..3 {
        let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
        for sa in [-1.0, 1.0] {
            for sb in [-1.0, 1.0] {
                let mut p = mid;
                p[a] += sa * (half[a] + 0.01);
                p[b] += sb * (half[b] + 0.01);
                let (v, _, stable) = at_closest(&sdf, &p, &cfg);
                assert!(!stable, "edge along {axis} ({sa}, {sb}): {v:.1}°");
                edges.push(v);
            }
        }
    }
    eprintln!("cracker box face variation (deg): {faces:.1?}");
    eprintln!("cracker box edge variation (deg): {edges:.1?}");
}

#[test]
fn soup_can_side_is_stable_and_rims_are_not() {
    // The scan stands on z = 0 with its axis along z.
    let mesh = ycb_scan("005_tomato_soup_can");
    let sdf = ObjectSdf::new(&mesh);
    let cfg = PatchConfig::default();
    let (lo, hi) = mesh.aabb().expect("vertices");
    let (cx, cy) = ((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0);
    let r = (hi.x - lo.x).min(hi.y - lo.y) / 2.0;
    let (mut side, mut rims) = (Vec::new(), Vec::new());
    for k in 0..8 {
        let psi = std::f64::consts::TAU * k as Real / 8.0 + 0.2;
        let (c, s) = (psi.cos(), psi.sin());
        for z in [0.35, 0.5, 0.65].map(|t| lo.z + t * (hi.z - lo.z)) {
            let p = Point3::new(cx + (r + 0.02) * c, cy + (r + 0.02) * s, z);
            let (v, n, stable) = at_closest(&sdf, &p, &cfg);
            assert!(n.z.abs() < 0.2, "side normal {n:?}");
            assert!(stable, "side at {psi:.2} rad, z {z:.3}: {v:.1}°");
            side.push(v);
        }
        for z in [hi.z + 0.02, lo.z - 0.02] {
            let p = Point3::new(cx + (r + 0.02) * c, cy + (r + 0.02) * s, z);
            let (v, _, stable) = at_closest(&sdf, &p, &cfg);
            assert!(!stable, "rim at {psi:.2} rad, z {z:.3}: {v:.1}°");
            rims.push(v);
        }
    }
    eprintln!("soup can side variation (deg): {side:.1?}");
    eprintln!("soup can rim variation (deg): {rims:.1?}");
}
