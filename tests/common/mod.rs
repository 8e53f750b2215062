//! Shared helpers for the integration tests.
#![allow(dead_code)]

use dexgrasp::geometry::mesh_io::load_mesh;
use dexgrasp::geometry::Mesh;
use dexgrasp::math::{Point3, Real, Vec3};
use dexgrasp::wrench::cone::TangentBasis;
use dexgrasp::wrench::qp::{QpSettings, WrenchSolution, WrenchStatus};
use dexgrasp::wrench::{Contact, FrictionModel, WrenchConfig};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

/// The reference assets: `$DEXGRASP_ASSETS`, else `../shared/assets` beside the repository.
pub fn assets_dir() -> PathBuf {
    let dir = std::env::var_os("DEXGRASP_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/assets"));
    assert!(
        dir.join("ycb/meshes").is_dir(),
        "reference assets not found at {}: put the shared folder beside the repository or set DEXGRASP_ASSETS",
        dir.display()
    );
    dir
}

/// The folder of real YCB scans, `NAME_textured.obj`.
pub fn ycb_dir() -> PathBuf {
    assets_dir().join("ycb/meshes")
}

/// The real scan `ycb_dir()/NAME_textured.obj` in its own (scan) frame, loaded and validated
/// by the library. For the body frame use `catalogue::find(NAME)?.load_scan(&ycb_dir())`.
pub fn ycb_scan(name: &str) -> Mesh {
    let path = ycb_dir().join(format!("{name}_textured.obj"));
    load_mesh(&path, 1.0).unwrap_or_else(|e| panic!("{e}"))
}

/// The Drake Allegro right-hand URDF.
pub fn allegro_urdf() -> PathBuf {
    assets_dir().join("allegro_drake/urdf/allegro_hand_description_right.urdf")
}

/// The six object names of the paper's dataset.
pub const YCB_NAMES: [&str; 6] = [
    "003_cracker_box",
    "004_sugar_box",
    "005_tomato_soup_can",
    "006_mustard_bottle",
    "009_gelatin_box",
    "010_potted_meat_can",
];

/// The four friction models of Eq. (5), exact cone first.
pub const FRICTION_MODELS: [FrictionModel; 4] = [
    FrictionModel::Circular,
    FrictionModel::InscribedPyramid { faces: 4 },
    FrictionModel::InscribedPyramid { faces: 8 },
    FrictionModel::PaperPyramid,
];

/// The wrench QP's configuration for the tests: `friction` and `mu`, f_min = 1 N, L = 5 cm.
pub fn wrench_cfg(friction: FrictionModel, mu: Real) -> WrenchConfig {
    WrenchConfig {
        mu,
        f_min: 1.0,
        friction,
        torque_length: 0.05,
    }
}

/// Clarabel at tol = 1e-11 and 100 iterations: the reference and finite-difference setting.
pub fn tight_qp_settings() -> QpSettings {
    QpSettings {
        tol: 1e-11,
        max_iter: 100,
        ..QpSettings::default()
    }
}

/// Contact on a sphere of radius `r` about the origin, in direction `dir` (outward normal).
pub fn on_sphere(r: Real, dir: Vec3) -> Contact {
    let n = dir.normalize();
    Contact {
        point: Point3::from(n * r),
        normal: n,
    }
}

/// A point on the ellipsoid with semi-axes `ax` at angles (θ, φ) and its outward normal.
pub fn on_ellipsoid(ax: &Vec3, th: Real, ph: Real) -> Contact {
    let p = Vec3::new(
        ax.x * th.sin() * ph.cos(),
        ax.y * th.sin() * ph.sin(),
        ax.z * th.cos(),
    );
    let n = p.component_div(&ax.component_mul(ax)).normalize();
    Contact {
        point: Point3::from(p),
        normal: n,
    }
}

/// `k` contacts uniform in (cos θ, φ) on the ellipsoid with semi-axes `ax`.
pub fn random_ellipsoid_set(rng: &mut ChaCha8Rng, ax: &Vec3, k: usize) -> Vec<Contact> {
    (0..k)
        .map(|_| {
            let z: Real = rng.random_range(-1.0..1.0);
            on_ellipsoid(ax, z.acos(), rng.random_range(0.0..std::f64::consts::TAU))
        })
        .collect()
}

/// Checks ∇_p J, ∇_n̂ J (three tangent directions per normal) and ∇_c J of a solve at
/// (`contacts`, `com`) against central differences of step `h`, to a worst relative error
/// of `tol`, with the reference axes of the first solve held fixed. `solve(cs, c, axes)`
/// solves with the given axes, or picks its own for `None`. The set must be out of closure
/// with J > 0.01. Returns the solution at (`contacts`, `com`).
pub fn check_gradient_central_differences(
    contacts: &[Contact],
    com: &Point3,
    h: Real,
    tol: Real,
    what: &str,
    mut solve: impl FnMut(&[Contact], &Point3, Option<&[Vec3]>) -> WrenchSolution,
) -> WrenchSolution {
    let s = solve(contacts, com, None);
    assert_eq!(s.status, WrenchStatus::NoClosure, "{what}");
    assert!(s.j > 0.01, "{what}: J = {}", s.j);
    let axes = s.reference_axes.clone();
    let mut j_at = |cs: &[Contact], c: &Point3| -> Real {
        solve(cs, c, (!axes.is_empty()).then_some(&axes[..])).j
    };
    let mut worst: Real = 0.0;
    for i in 0..contacts.len() {
        for d in 0..3 {
            let (mut cp, mut cm) = (contacts.to_vec(), contacts.to_vec());
            cp[i].point[d] += h;
            cm[i].point[d] -= h;
            let fd = (j_at(&cp, com) - j_at(&cm, com)) / (2.0 * h);
            let g = s.grad_points[i][d];
            worst = worst.max((fd - g).abs() / (1.0 + g.abs()));
        }
        let b = TangentBasis::new(&contacts[i].normal).unwrap();
        for v in [b.t1, b.t2, (b.t1 - b.t2 * 0.3).normalize()] {
            let (mut cp, mut cm) = (contacts.to_vec(), contacts.to_vec());
            cp[i].normal = (contacts[i].normal + v * h).normalize();
            cm[i].normal = (contacts[i].normal - v * h).normalize();
            let fd = (j_at(&cp, com) - j_at(&cm, com)) / (2.0 * h);
            let g = s.grad_normals[i].dot(&v);
            worst = worst.max((fd - g).abs() / (1.0 + g.abs()));
        }
    }
    for d in 0..3 {
        let (mut cp, mut cm) = (*com, *com);
        cp[d] += h;
        cm[d] -= h;
        let fd = (j_at(contacts, &cp) - j_at(contacts, &cm)) / (2.0 * h);
        worst = worst.max((fd - s.grad_com[d]).abs() / (1.0 + s.grad_com[d].abs()));
    }
    assert!(worst < tol, "{what}: worst relative gradient error {worst}");
    s
}

/// The built-in soup can standing upright on the table: the object and its body → world pose.
pub fn upright_soup_can() -> (dexgrasp::geometry::object::Object, dexgrasp::math::Iso3) {
    let object =
        dexgrasp::geometry::object::Object::from_catalogue("005_tomato_soup_can", None).unwrap();
    let poses = dexgrasp::geometry::rest_pose::stable_rest_poses(
        &object.mesh,
        &object.com,
        &Default::default(),
    )
    .unwrap();
    let pose = poses
        .iter()
        .find(|p| p.facet_normal_body.y.abs() > 0.99)
        .expect("the can has an upright rest pose")
        .body_to_world;
    (object, pose)
}

/// Points on a sphere, ~`spacing` apart (Fibonacci lattice).
pub fn sphere_points(c: &Point3, r: Real, spacing: Real) -> Vec<Point3> {
    let n = (4.0 * std::f64::consts::PI * r * r / (spacing * spacing)).ceil() as usize;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as Real + 0.5) / n as Real;
            let rho = (1.0 - z * z).sqrt();
            let t = golden * i as Real;
            c + Vec3::new(rho * t.cos(), rho * t.sin(), z) * r
        })
        .collect()
}

/// Half the built-in soup can's length (body y, with its 1 mm skin), metres.
pub const CAN_HALF_LENGTH: Real = 0.5 * (0.0999 + 0.002);

/// The built-in soup can standing upright (body y → world z) on the table, centred on the z
/// axis.
pub fn standing_can_pose() -> dexgrasp::math::Iso3 {
    dexgrasp::math::Iso3::from_parts(
        Vec3::new(0.0, 0.0, CAN_HALF_LENGTH).into(),
        dexgrasp::math::UnitQuat::from_scaled_axis(Vec3::x() * std::f64::consts::FRAC_PI_2),
    )
}

/// A certified grasp of `object` placed by `pose`: three placements 120° apart, 4 cm around
/// its centre of mass in the body x–z plane, refined by IK and the bilevel step.
pub fn refined_ring(
    model: &dexgrasp::hand::HandModel,
    object: &dexgrasp::geometry::object::Object,
    pose: dexgrasp::math::Iso3,
) -> dexgrasp::hand::HandConfig {
    use dexgrasp::optimisation::{refine, RefineConfig};
    let scene = dexgrasp::grasp::Scene::new(model, object, pose);
    let ring: Vec<Point3> = [0.0, 120.0, 240.0]
        .iter()
        .map(|d: &Real| {
            let t = d.to_radians();
            scene.body_to_world * (object.com + Vec3::new(0.04 * t.cos(), 0.0, 0.04 * t.sin()))
        })
        .collect();
    let out = refine(&scene, &ring, &RefineConfig::default(), true).unwrap();
    out.config().clone()
}

/// The analytic proposer of `scene` with the default settings, on its observed cloud of 2048
/// points (seed 0), as `infer --proposer analytic` builds it.
pub fn default_analytic<'s, 'a>(
    scene: &'s dexgrasp::grasp::Scene<'a>,
) -> dexgrasp::pipeline::proposers::AnalyticProposer<'s, 'a> {
    let (points, normals) =
        dexgrasp::pipeline::plan_grasps::observed_cloud(scene, 2048, 0).unwrap();
    dexgrasp::pipeline::proposers::AnalyticProposer::new(
        scene,
        &points,
        &normals,
        &Default::default(),
        &Default::default(),
        0,
    )
    .unwrap()
}

/// The farthest points an analytic proposer built with `config` and construction seed `seed`
/// starts its candidates from (`AnalyticProposer::new` seeds the sampling with
/// `indexed_seed(seed, 0)`), before its stability and fit filters.
pub fn proposer_farthest_points(
    points: &[Point3],
    normals: &[Vec3],
    config: &dexgrasp::pipeline::proposers::AnalyticConfig,
    seed: u64,
) -> dexgrasp::dataset::candidates::SurfacePoints {
    dexgrasp::pipeline::proposers::farthest_points(
        points,
        normals,
        config.points,
        config.table_margin,
        dexgrasp::seed::indexed_seed(seed, 0),
    )
}

/// A proposer that never certifies: every placement is NaN. Counts the placements asked of it.
pub struct Hopeless(pub usize);

impl dexgrasp::pipeline::plan_grasps::PlacementProposer for Hopeless {
    fn propose(&mut self, count: usize, _seed: u64) -> dexgrasp::Result<Vec<[Point3; 3]>> {
        self.0 += count;
        Ok(vec![[Point3::new(Real::NAN, 0.0, 0.0); 3]; count])
    }
}

/// A planning run with the analytic proposer `proposer` as its only source.
pub fn analytic_run(
    scene: &dexgrasp::grasp::Scene,
    proposer: &mut dexgrasp::pipeline::proposers::AnalyticProposer,
    config: &dexgrasp::pipeline::plan_grasps::PlanConfig,
) -> dexgrasp::pipeline::plan_grasps::PlanReport {
    use dexgrasp::pipeline::plan_grasps::{plan_sources, Proposers, TaggedProposer};
    let proposers = Proposers {
        primary: TaggedProposer {
            source: dexgrasp::pipeline::proposers::ProposalSource::Analytic,
            proposer,
        },
        fallback: None,
    };
    plan_sources(scene, proposers, config, |_, _| {}).unwrap()
}
