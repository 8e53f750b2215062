//! The point-cloud path against the same object with its mesh: clouds sampled from the real
//! YCB scans standing on the table, their estimated normals, the cloud surface's signed
//! distance, closest points and normals against the mesh `ObjectSdf`, and a soup-can grasp
//! refined on the cloud and certified against the real scan.

mod common;

use common::{ycb_dir, YCB_NAMES};
use dexgrasp::geometry::cloud::CloudSurfaceConfig;
use dexgrasp::geometry::cloud::{estimate_normals, PointCloud, TABLE_CLEARANCE};
use dexgrasp::geometry::object::Object;
use dexgrasp::geometry::rest_pose::stable_rest_poses;
use dexgrasp::geometry::sample::{sample_area_weighted, sample_poisson_disk, SurfaceSample};
use dexgrasp::geometry::sdf::ObjectSdf;
use dexgrasp::geometry::topology::is_boundary_free;
use dexgrasp::geometry::Mesh;
use dexgrasp::grasp::certify::{certify, CertifyConfig};
use dexgrasp::grasp::Scene;
use dexgrasp::hand::HandModel;
use dexgrasp::math::{Iso3, Point3, Real};
use dexgrasp::optimisation::{refine, RefineConfig};
use std::sync::Arc;

/// Cloud spacing: the Poisson-disk distance of the collision samples, 1.5 mm.
const SPACING: Real = 0.0015;

/// The real scan standing in its most likely rest pose: the world mesh and the pose.
fn standing(name: &str) -> (Object, Iso3, Mesh) {
    let object = Object::from_catalogue(name, Some(&ycb_dir())).unwrap();
    let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
    let pose = poses[0].body_to_world;
    let world = object.mesh.transformed(&pose);
    (object, pose, world)
}

/// A cloud as a camera ring would give it: Poisson-disk points of the world mesh, those on
/// the table dropped, no normals.
fn cloud_of(world: &Mesh, seed: u64) -> (PointCloud, Vec<SurfaceSample>) {
    let samples: Vec<SurfaceSample> = sample_poisson_disk(world, SPACING, None, seed)
        .unwrap()
        .into_iter()
        .filter(|s| s.point.z >= TABLE_CLEARANCE)
        .collect();
    let cloud = PointCloud::new(
        format!("cloud of {}", world.source),
        samples.iter().map(|s| s.point).collect(),
        None,
    );
    (cloud, samples)
}

/// One scan standing on the table, its cloud and the cloud object, built once per test run
/// and shared by the tests below.
struct Fixture {
    name: &'static str,
    world: Mesh,
    mesh_sdf: ObjectSdf,
    samples: Vec<SurfaceSample>,
    object: Object,
}

fn fixtures() -> &'static [Fixture] {
    static ALL: std::sync::OnceLock<Vec<Fixture>> = std::sync::OnceLock::new();
    ALL.get_or_init(|| {
        YCB_NAMES
            .iter()
            .map(|&name| {
                let (_, _, world) = standing(name);
                let mesh_sdf = ObjectSdf::new(&world);
                let (cloud, samples) = cloud_of(&world, 1);
                let object =
                    Object::from_cloud(name, cloud, None, CloudSurfaceConfig::default()).unwrap();
                Fixture {
                    name,
                    world,
                    mesh_sdf,
                    samples,
                    object,
                }
            })
            .collect()
    })
}

fn quantile(v: &mut [Real], q: Real) -> Real {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as Real * q).round() as usize]
}

/// Surface samples of the world mesh at least 1 cm above the table (clear of the unseen base).
fn probes(world: &Mesh, n: usize, seed: u64) -> Vec<SurfaceSample> {
    sample_area_weighted(world, n, seed)
        .unwrap()
        .into_iter()
        .filter(|s| s.point.z >= 0.01)
        .collect()
}

/// Features thinner than this are below the cloud's resolution: 16 neighbours at 1.5 mm
/// spacing span about 3 mm, so PCA sees a thinner wall (the soup can's 2 mm rim lip) as one
/// sheet.
const RESOLVABLE: Real = 0.004;

/// Whether the scan at surface point `p` with normal `n` is one sheet at the cloud's
/// resolution: the mesh distance is −4 mm at 4 mm behind it and +4 mm at 4 mm in front of it
/// (to within 1 mm).
fn resolvable(mesh: &ObjectSdf, p: &Point3, n: &dexgrasp::math::Vec3) -> bool {
    let back = mesh.signed_distance(&(p - n * RESOLVABLE));
    let front = mesh.signed_distance(&(p + n * RESOLVABLE));
    (back + RESOLVABLE).abs() < 0.001 && (front - RESOLVABLE).abs() < 0.001
}

#[test]
fn estimated_normals_match_the_scan_normals() {
    for f in fixtures() {
        let (name, mesh_sdf, samples) = (f.name, &f.mesh_sdf, &f.samples);
        // The cloud object's normals are `estimate_normals(points, 16)`, checked here.
        let surface = f.object.cloud_surface().unwrap();
        let normals = surface.normals();
        let direct = estimate_normals(surface.points(), 16).unwrap();
        assert!(normals
            .iter()
            .zip(&direct)
            .all(|(a, b)| (a - b).norm() < 1e-12));
        let all: Vec<(bool, Real)> = samples
            .iter()
            .zip(normals)
            .map(|(s, n)| {
                let a = s.normal.dot(n).clamp(-1.0, 1.0).acos().to_degrees();
                (resolvable(mesh_sdf, &s.point, &s.normal), a)
            })
            .collect();
        let raw_flipped = all.iter().filter(|(_, a)| *a > 90.0).count() as Real / all.len() as Real;
        let mut angles: Vec<Real> = all.iter().filter(|(r, _)| *r).map(|(_, a)| *a).collect();
        let flipped = angles.iter().filter(|&&a| a > 90.0).count() as Real / angles.len() as Real;
        let median = quantile(&mut angles, 0.5);
        let p90 = quantile(&mut angles, 0.9);
        eprintln!(
            "{name}: {} points ({} resolvable), normal error median {median:.2}°, p90 {p90:.2}°, flipped {:.3} % (all points: {:.3} %)",
            normals.len(),
            angles.len(),
            100.0 * flipped,
            100.0 * raw_flipped
        );
        assert!(
            raw_flipped <= 0.05,
            "{name}: {:.3} % of all flipped",
            100.0 * raw_flipped
        );
        assert!(flipped <= 0.005, "{name}: {:.3} % flipped", 100.0 * flipped);
        assert!(median <= 3.0 && p90 <= 15.0, "{name}: {median}° / {p90}°");
    }
}

#[test]
fn cloud_surface_matches_the_scan_near_the_surface() {
    // The fitted surface itself, and the closed mesh of it the planner works on.
    for f in fixtures() {
        assert!(f.object.sdf.mesh().is_some() && f.object.sdf.cloud().is_none());
        assert!(is_boundary_free(&f.object.mesh), "{}", f.name);
    }
    let fitted = |f: &Fixture| ObjectSdf::Cloud(Arc::clone(f.object.fitted.as_ref().unwrap()));
    matches_the_scan("fitted surface", |f| fitted(f));
    matches_the_scan("closed mesh", |f| f.object.sdf.clone());
}

/// The signed distance `sdf_of` gives each fixture against its scan's.
fn matches_the_scan(what: &str, sdf_of: impl Fn(&Fixture) -> ObjectSdf) {
    let mut worst = (0.0, 0.0, 0.0);
    for f in fixtures() {
        let (name, world, mesh_sdf, object) = (f.name, &f.world, &f.mesh_sdf, &f.object);
        let cloud_sdf = &sdf_of(f);
        // The tip band and a little beyond: offsets 2–14 mm outside along the mesh normal.
        let mut dd = Vec::new();
        let mut dc = Vec::new();
        let mut dn = Vec::new();
        for (i, s) in probes(world, 600, 3).iter().enumerate() {
            let off = 0.002 + 0.012 * (i as Real * 0.618034).fract();
            let x = s.point + s.normal * off;
            let (m, c) = (mesh_sdf.query(&x), cloud_sdf.query(&x));
            // Only probes whose own face is nearest, and whose nearest surface is a sheet the
            // cloud resolves.
            if (m.distance - off).abs() > 0.25 * off || !resolvable(mesh_sdf, &m.closest, &m.normal)
            {
                continue;
            }
            dd.push((c.distance - m.distance).abs());
            dc.push((c.closest - m.closest).norm());
            dn.push(c.normal.dot(&m.normal).clamp(-1.0, 1.0).acos().to_degrees());
        }
        let (d50, d95) = (quantile(&mut dd, 0.5), quantile(&mut dd, 0.95));
        let (c50, c95) = (quantile(&mut dc, 0.5), quantile(&mut dc, 0.95));
        let (n50, n95) = (quantile(&mut dn, 0.5), quantile(&mut dn, 0.95));
        eprintln!(
            "{name} ({what}): {} probes, |Δd| median {:.3} mm p95 {:.3} mm, |Δc| median {:.3} mm p95 {:.3} mm, normal median {n50:.2}° p95 {n95:.2}°, support R {:.2} mm",
            dd.len(),
            1e3 * d50,
            1e3 * d95,
            1e3 * c50,
            1e3 * c95,
            1e3 * object.cloud_surface().unwrap().support_radius()
        );
        worst = (
            Real::max(worst.0, d95),
            Real::max(worst.1, c95),
            Real::max(worst.2, n95),
        );
        // The tip band is 3.6 mm wide and IK aims at its middle: ±0.5 mm keeps a tip inside.
        assert!(d95 <= 0.0005, "{name}: distance p95 {d95}");
        assert!(c95 <= 0.002, "{name}: closest-point p95 {c95}");
        // Normal errors sit on the creases the surface rounds over R ≈ 6 mm; the median is
        // what most contacts see. The closed mesh's facets, 1 mm apart, chord the tightest
        // crease (the soup can's lid lip: 11.3° on the fitted surface, 13.5° on the mesh).
        let n95_max = if what == "closed mesh" { 15.0 } else { 12.0 };
        assert!(
            n50 <= 3.0 && n95 <= n95_max,
            "{name}: normal median {n50}°, p95 {n95}°"
        );
    }
    eprintln!(
        "worst p95 over the six scans ({what}): |Δd| {:.3} mm, |Δc| {:.3} mm, normal {:.2}°",
        1e3 * worst.0,
        1e3 * worst.1,
        worst.2
    );
}

#[test]
fn signs_agree_with_the_scan_at_3_and_10_mm() {
    for f in fixtures() {
        let (name, world, mesh_sdf, object) = (f.name, &f.world, &f.mesh_sdf, &f.object);
        for off in [0.003, -0.003, 0.010, -0.010] {
            let mut agree = 0usize;
            let mut total = 0usize;
            for s in probes(world, 400, 5) {
                let x = s.point + s.normal * off;
                let mq = mesh_sdf.query(&x);
                let m = mq.distance;
                // Only where the mesh agrees the probe is about `off` from the surface (not
                // across a thin wall or a concavity) and its nearest surface is resolvable.
                if (m - off).abs() > 0.25 * off.abs()
                    || !resolvable(mesh_sdf, &mq.closest, &mq.normal)
                {
                    continue;
                }
                total += 1;
                let ok = object.sdf.signed_distance(&x).signum() == m.signum();
                agree += usize::from(ok);
            }
            let rate = agree as Real / total as Real;
            eprintln!(
                "{name}: offset {:+.0} mm, sign agreement {agree}/{total}",
                1e3 * off
            );
            assert!(
                total >= 100 && rate >= 0.98,
                "{name} at {off}: {agree}/{total}"
            );
        }
    }
}

/// Away from the surface too, where the hand's links are: a cloud of each scan with the
/// scan's own normals, and points up to 5 cm from the scan, at least 3 mm from it by the mesh
/// and 1 cm above the table (clear of the unseen base).
#[test]
fn signs_agree_with_the_scan_up_to_5_cm_away_given_the_normals() {
    use rand::{Rng, SeedableRng};
    for f in fixtures() {
        let cloud = PointCloud::new(
            f.name,
            f.samples.iter().map(|s| s.point).collect(),
            Some(f.samples.iter().map(|s| s.normal).collect()),
        );
        let object =
            Object::from_cloud(f.name, cloud, None, CloudSurfaceConfig::default()).unwrap();
        let (lo, hi) = f.world.aabb().unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut wrong, mut total) = (0usize, 0usize);
        while total < 2000 {
            let x = Point3::new(
                rng.random_range(lo.x - 0.05..hi.x + 0.05),
                rng.random_range(lo.y - 0.05..hi.y + 0.05),
                rng.random_range(0.01..hi.z + 0.05),
            );
            let m = f.mesh_sdf.signed_distance(&x);
            if m.abs() < 0.003 || m > 0.05 {
                continue;
            }
            total += 1;
            wrong += usize::from(object.sdf.signed_distance(&x).signum() != m.signum());
        }
        eprintln!("{}: {wrong} of {total} signs wrong", f.name);
        assert!(wrong * 100 <= total, "{}: {wrong} of {total}", f.name);
    }
}

/// 120° placements on the real soup-can scan, refined on a cloud of the scan: at least two of
/// three certify on the cloud, and every one that does certifies, from the configuration
/// alone, on the real mesh.
#[test]
fn soup_can_grasp_refined_on_the_cloud_certifies_on_the_scan() {
    let model = HandModel::allegro_right();
    let object = Object::from_catalogue("005_tomato_soup_can", Some(&ycb_dir())).unwrap();
    let poses = stable_rest_poses(&object.mesh, &object.com, &Default::default()).unwrap();
    let upright = poses
        .iter()
        .find(|p| p.facet_normal_body.y.abs() > 0.99)
        .expect("the can has an upright rest pose")
        .body_to_world;
    let mesh_scene = Scene::new(&model, &object, upright);
    let world = object.mesh.transformed(&upright);
    let (cloud, _) = cloud_of(&world, 6);
    let cloud_object =
        Object::from_cloud("soup can cloud", cloud, None, CloudSurfaceConfig::default()).unwrap();
    eprintln!(
        "cloud object: {} points, mass {:.3} kg, com error {:.2} mm",
        cloud_object.mesh.vertices.len(),
        cloud_object.mass,
        1e3 * (cloud_object.com - upright * object.com).norm()
    );
    let cloud_scene = Scene::new(&model, &cloud_object, Iso3::identity());
    let config = RefineConfig::default();
    let cfg_mesh = CertifyConfig::for_scene(&mesh_scene);
    let cfg_cloud = CertifyConfig::for_scene(&cloud_scene);
    let mut on_cloud_certified = 0;
    for offset in [40.0, 200.0, 300.0] {
        // Mid-height points on the side at 120° spacing, 4 cm from the axis (projected onto
        // the surface by the refinement).
        let p: Vec<Point3> = [offset, offset + 120.0, offset + 240.0]
            .iter()
            .map(|d: &Real| {
                let t = d.to_radians();
                upright * (object.com + nalgebra::Vector3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin()))
            })
            .collect();
        let on_mesh = refine(&mesh_scene, &p, &config, true).unwrap();
        let mesh_cert = certify(&mesh_scene, on_mesh.config(), &cfg_mesh).unwrap();
        let on_cloud = refine(&cloud_scene, &p, &config, true).unwrap();
        let cloud_cert = certify(&cloud_scene, on_cloud.config(), &cfg_cloud).unwrap();
        let cross = certify(&mesh_scene, on_cloud.config(), &cfg_mesh).unwrap();
        eprintln!(
            "offset {offset}: mesh-refined certifies on mesh {} | cloud-refined certifies on cloud {} and on the scan {} (tip d on scan {:?} mm, J {:.2e}, clearance {:.2} mm) {:?}",
            mesh_cert.certified,
            cloud_cert.certified,
            cross.certified,
            cross.metrics.tip_signed_distances.iter().map(|d| (1e4 * d).round() / 10.0).collect::<Vec<_>>(),
            cross.metrics.wrench_residual,
            1e3 * cross.metrics.min_link_clearance,
            cross.failures
        );
        // Whatever certifies on the cloud must certify on the real scan, from q alone.
        assert_eq!(
            cloud_cert.certified, cross.certified,
            "{:?}",
            cross.failures
        );
        on_cloud_certified += usize::from(cloud_cert.certified);
    }
    assert!(
        on_cloud_certified >= 2,
        "{on_cloud_certified}/3 certify on the cloud"
    );
}

mod files {
    use dexgrasp::geometry::cloud::{load_cloud, CloudError};
    use dexgrasp::math::Real;
    use std::io::Write;
    use std::path::{Path, PathBuf};

    /// Points of a 6 cm cube's top and sides, 2 cm above the table, with normals.
    fn rows() -> Vec<[Real; 6]> {
        let mut out = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                let (x, y) = (0.01 * i as Real, 0.01 * j as Real);
                out.push([x, y, 0.08, 0.0, 0.0, 1.0]);
                out.push([x, 0.0, 0.02 + y, 0.0, -1.0, 0.0]);
            }
        }
        out
    }

    fn write(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> PathBuf {
        let p = dir.path().join(name);
        std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
        p
    }

    fn check_same(path: &Path, with_normals: bool) {
        let c = load_cloud(path, 1.0).unwrap_or_else(|e| panic!("{e}"));
        let want = rows();
        assert_eq!(c.points.len(), want.len(), "{}", path.display());
        for (p, r) in c.points.iter().zip(&want) {
            assert!((p - dexgrasp::math::Point3::new(r[0], r[1], r[2])).norm() < 1e-6);
        }
        assert_eq!(c.normals.is_some(), with_normals);
        if let Some(n) = &c.normals {
            assert!(n.iter().zip(&want).all(|(n, r)| (n.z - r[5]).abs() < 1e-6));
        }
    }

    #[test]
    fn xyz_ply_and_pcd_ascii_binary_compressed_read_the_same_points() {
        let dir = tempfile::tempdir().unwrap();
        let r = rows();
        let text: String = r
            .iter()
            .map(|v| format!("{} {} {} {} {} {}\n", v[0], v[1], v[2], v[3], v[4], v[5]))
            .collect();
        check_same(
            &write(&dir, "a.xyz", format!("# comment\n\n{text}").as_bytes()),
            true,
        );
        let xyz3: String = r
            .iter()
            .map(|v| format!("{},{},{}\n", v[0], v[1], v[2]))
            .collect();
        check_same(&write(&dir, "b.txt", xyz3.as_bytes()), false);

        let ply_head = |fmt: &str| {
            format!("ply\nformat {fmt} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nend_header\n", r.len())
        };
        check_same(
            &write(
                &dir,
                "c.ply",
                format!("{}{text}", ply_head("ascii")).as_bytes(),
            ),
            true,
        );
        let mut bin = ply_head("binary_little_endian").into_bytes();
        for v in &r {
            for x in v {
                bin.extend_from_slice(&(*x as f32).to_le_bytes());
            }
        }
        check_same(&write(&dir, "d.ply", &bin), true);

        let pcd_head = |data: &str| {
            format!("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z curvature\nSIZE 4 4 4 4 4 4 4\nTYPE F F F F F F F\nCOUNT 1 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n", n = r.len())
        };
        let ascii: String = r
            .iter()
            .map(|v| {
                format!(
                    "{} {} {} {} {} {} 0.5\n",
                    v[0], v[1], v[2], v[3], v[4], v[5]
                )
            })
            .collect();
        check_same(
            &write(
                &dir,
                "e.pcd",
                format!("{}{ascii}", pcd_head("ascii")).as_bytes(),
            ),
            true,
        );
        let mut bin = pcd_head("binary").into_bytes();
        for v in &r {
            for x in v.iter().chain(&[0.5]) {
                bin.extend_from_slice(&(*x as f32).to_le_bytes());
            }
        }
        check_same(&write(&dir, "f.pcd", &bin), true);
        // binary_compressed: field-major bytes in an LZF block of literal runs (≤ 32 bytes).
        let mut raw = Vec::new();
        for k in 0..7 {
            for v in &r {
                let x = if k < 6 { v[k] } else { 0.5 };
                raw.extend_from_slice(&(x as f32).to_le_bytes());
            }
        }
        let mut lzf = Vec::new();
        for chunk in raw.chunks(32) {
            lzf.push((chunk.len() - 1) as u8);
            lzf.extend_from_slice(chunk);
        }
        let mut bin = pcd_head("binary_compressed").into_bytes();
        bin.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
        bin.extend_from_slice(&(raw.len() as u32).to_le_bytes());
        bin.extend_from_slice(&lzf);
        check_same(&write(&dir, "g.pcd", &bin), true);
    }

    #[test]
    fn bad_clouds_are_errors_naming_file_field_and_fix() {
        let dir = tempfile::tempdir().unwrap();
        let msg = |name: &str, body: &str| {
            let p = write(&dir, name, body.as_bytes());
            let e = load_cloud(&p, 1.0).unwrap_err();
            let s = e.to_string();
            assert!(s.contains(name), "{s}");
            (e, s)
        };
        let (e, _) = msg("empty.xyz", "");
        assert!(matches!(e, CloudError::Empty { .. }), "{e}");
        let (e, s) = msg("nan.xyz", "0 0 0.05\n0.05 nan 0.05\n0.06 0.0 0.1\n");
        assert!(
            matches!(
                e,
                CloudError::NonFinite {
                    point: 1,
                    field: "y",
                    ..
                }
            ),
            "{s}"
        );
        let (e, s) = msg("mm.xyz", "0 0 5\n60 0 50\n30 30 80\n");
        assert!(
            matches!(e, CloudError::Units { .. }) && s.contains("--scale 0.001"),
            "{s}"
        );
        let (e, s) = msg("ragged.xyz", "0 0 0.05\n0.05 0.05\n");
        assert!(
            matches!(e, CloudError::Parse { .. }) && s.contains("line 2"),
            "{s}"
        );
        let (e, s) = msg("word.xyz", "0 0 0.05\n0.05 abc 0.05\n");
        assert!(
            s.contains("field y") && matches!(e, CloudError::Parse { .. }),
            "{s}"
        );
        let (e, s) = msg("table.xyz", "0 0 0.001\n0.1 0 -0.02\n0.05 0.05 0.0\n");
        assert!(
            matches!(e, CloudError::Empty { .. }) && s.contains("table"),
            "{s}"
        );
        let (e, _) = msg("zero_normal.xyz", "0 0 0.05 0 0 0\n0.1 0 0.05 0 0 1\n");
        assert!(matches!(e, CloudError::BadNormal { point: 0, .. }), "{e}");
        let (e, _) = msg("c.obj", "v 0 0 0\n");
        assert!(matches!(e, CloudError::UnsupportedFormat { .. }), "{e}");
        let (e, s) = msg("short.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA binary\n\x01\x02");
        assert!(
            matches!(e, CloudError::Parse { .. }) && s.contains("truncated"),
            "{s}"
        );
        let (e, s) = msg("noxyz.pcd", "VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
        assert!(
            matches!(e, CloudError::Parse { .. }) && s.contains("x, y or z"),
            "{s}"
        );
        let p = write(&dir, "ok.xyz", b"0 0 0.05\n0.05 0 0.05\n0 0.05 0.1\n");
        assert!(matches!(
            load_cloud(&p, -1.0),
            Err(CloudError::InvalidScale { .. })
        ));
        // Table points and all-NaN (no-return) points are dropped, the rest kept.
        let p = write(
            &dir,
            "mixed.xyz",
            b"0 0 0.001\nnan nan nan\n0 0 0.05\n0.05 0 0.05\n0 0.05 0.1\n",
        );
        assert_eq!(load_cloud(&p, 1.0).unwrap().points.len(), 3);
    }

    /// The named bugs of issue 15: each was an abort, an index out of bounds or a grammar error
    /// at 1:1, and is now a parse error that names the file, the field and the fix.
    #[test]
    fn hostile_headers_and_values_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let parse = |name: &str, body: &[u8]| {
            let p = write(&dir, name, body);
            let e = load_cloud(&p, 1.0).unwrap_err();
            let s = e.to_string();
            assert!(
                matches!(e, CloudError::Parse { .. }) && s.contains(name),
                "{s}"
            );
            s
        };
        let head = |fields: &str, counts: &str, wh: &str, points: &str, data: &str| {
            format!("VERSION 0.7\nFIELDS {fields}\nSIZE 4 4 4\nTYPE F F F\nCOUNT {counts}\n{wh}POINTS {points}\nDATA {data}\n")
        };
        // A header claiming 4e9 points over one data line: checked before any allocation.
        for data in ["ascii", "binary", "binary_compressed"] {
            let mut f = head("x y z", "1 1 1", "", "4000000000", data).into_bytes();
            f.extend_from_slice(b"0.01 0.02 0.03\n");
            let s = parse(&format!("huge_{data}.pcd"), &f);
            assert!(
                s.contains("POINTS 4000000000") && s.contains("truncated"),
                "{s}"
            );
        }
        let f = head("x y z", "1 0 1", "", "1", "ascii") + "0.01 0.05\n";
        let s = parse("count0.pcd", f.as_bytes());
        assert!(s.contains("COUNT of field `y` is 0"), "{s}");
        let f = head(
            "x y z",
            "1 1 1",
            "WIDTH 4294967296\nHEIGHT 4294967296\n",
            "1",
            "ascii",
        ) + "0.01 0.02 0.03\n";
        let s = parse("overflow.pcd", f.as_bytes());
        assert!(s.contains("overflows"), "{s}");
        let f = head("x y z", "1 1 1", "WIDTH 2\nHEIGHT 2\n", "3", "ascii")
            + "0.01 0.02 0.03\n0.02 0.02 0.03\n0.03 0.02 0.03\n";
        let s = parse("wh.pcd", f.as_bytes());
        assert!(s.contains("POINTS 3 ≠ WIDTH × HEIGHT = 4"), "{s}");
        // binary_compressed size words larger than the file or than LZF can expand to.
        let mut f = head("x y z", "1 1 1", "", "1", "binary_compressed").into_bytes();
        f.extend_from_slice(&4_000_000_000u32.to_le_bytes());
        f.extend_from_slice(&12u32.to_le_bytes());
        f.extend_from_slice(&[11; 13]);
        let s = parse("csize.pcd", &f);
        assert!(s.contains("size word says 4000000000"), "{s}");
        let mut f = head("x y z", "1 1 1", "", "1", "binary_compressed").into_bytes();
        f.extend_from_slice(&[0u8; 8]);
        let s = parse("rsize.pcd", &f);
        assert!(s.contains("raw size 0"), "{s}");

        let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0.05\nnan 0.05 0.05\n0 0.05 0.1\n";
        let s = parse("nan.ply", ply.as_bytes());
        assert!(
            s.contains("element `vertex` row 1: value `nan` is not finite"),
            "{s}"
        );
        let ply = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x01\x02";
        let s = parse("huge.ply", ply.as_bytes());
        assert!(s.contains("4000000000 `vertex` rows"), "{s}");
    }

    #[test]
    fn a_missing_file_names_the_os_error_once() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.pcd");
        let e = load_cloud(&missing, 1.0).unwrap_err();
        let CloudError::Io { path, error } = &e else {
            panic!("expected Io, got {e}")
        };
        assert_eq!(path, &missing);
        let os = error.to_string();
        // The binaries print the whole chain (`{:#}`).
        let chain = format!("{:#}", anyhow::Error::new(e));
        assert_eq!(chain.matches(&os).count(), 1, "{chain}");
        assert!(chain.contains("missing.pcd"), "{chain}");
    }
}

/// `n` points evenly over a sphere of radius `r` resting on the table.
fn ball_points(n: usize, r: f64) -> Vec<Point3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - z * z).sqrt();
            let t = golden * i as f64;
            Point3::new(r * s * t.cos(), r * s * t.sin(), r * (1.0 + z))
        })
        .collect()
}

#[test]
fn a_cloud_over_the_limit_is_thinned_deterministically_below_it() {
    use dexgrasp::geometry::cloud::{downsample_to, DEFAULT_MAX_SURFACE_POINTS};
    assert_eq!(DEFAULT_MAX_SURFACE_POINTS, 200_000);
    let cloud = PointCloud::new("ball", ball_points(20_000, 0.04), None);
    let (same, cell) = downsample_to(cloud.clone(), 20_000).unwrap();
    assert!(cell.is_none());
    assert_eq!(same.points, cloud.points);
    let (thin, cell) = downsample_to(cloud.clone(), 3_000).unwrap();
    let cell = cell.unwrap();
    assert!(thin.points.len() <= 3_000, "{}", thin.points.len());
    // Not thinned far past the limit: the side grows by small steps.
    assert!(thin.points.len() >= 1_000, "{}", thin.points.len());
    assert_eq!(thin.points, cloud.voxel_downsample(cell).unwrap().points);
    let (again, _) = downsample_to(cloud, 3_000).unwrap();
    assert_eq!(again.points, thin.points);

    // Object::from_cloud applies the limit of its config, after dropping the points on the
    // table as a cloud read from a file has them dropped (the ball touches z = 0).
    let mut lifted = PointCloud::new("ball", ball_points(20_000, 0.04), None);
    let dropped = lifted.drop_below(dexgrasp::geometry::cloud::TABLE_CLEARANCE);
    assert!(dropped > 0, "the ball reaches the table");
    let (thin, _) = downsample_to(lifted, 3_000).unwrap();
    let config = CloudSurfaceConfig {
        max_points: 3_000,
        ..Default::default()
    };
    let o = Object::from_cloud(
        "ball",
        PointCloud::new("ball", ball_points(20_000, 0.04), None),
        None,
        config,
    )
    .unwrap();
    assert_eq!(o.cloud_surface().unwrap().points(), &thin.points[..]);
    let volume = 4.0 / 3.0 * std::f64::consts::PI * 0.04f64.powi(3);
    // The shadow hull of a ball: the ball plus the cylinder below its equator, half a ball
    // more in volume... bounded by the cylinder r²·2r.
    assert!(o.mass > 500.0 * volume * 0.9, "{}", o.mass);
    assert!(
        o.mass < 500.0 * 2.0 * std::f64::consts::PI * 0.04f64.powi(3),
        "{}",
        o.mass
    );
}
