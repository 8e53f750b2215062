//! Stage 1, the plan: per object and rest pose, the candidates, the network-input cloud, the
//! pruned and shuffled triples, and the list of IK attempts cut into work units. Every
//! process computes it identically.

use super::config::{GenConfig, ObjectSource};
use super::schedule::Progress;
use crate::dataset::candidates::{sample_candidates, stable_candidates, HandSpan, SurfacePoints};
use crate::dataset::records::CloudRecord;
use crate::dataset::triples::{enumerate_triples, select_attempts, QpStage};
use crate::dataset::units::{Plan, PosePlan};
use crate::dataset::DatasetError;
use crate::geometry::camera::{complete_cloud, render_object, sample_cameras};
use crate::geometry::mesh_io::validate;
use crate::geometry::object::Object;
use crate::geometry::procedural::procedural_shape;
use crate::geometry::rest_pose::{stable_rest_poses, RestPose, RestPoseConfig};
use crate::grasp::certify::CertifyConfig;
use crate::grasp::json::{ObjectRecord, PoseRecord};
use crate::grasp::Scene;
use crate::hand::HandModel;
use crate::math::{Iso3, Real};
use crate::seed::named_seed;
use crate::wrench::WrenchConfig;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

/// A pose's plan with what the workers need.
pub(super) struct PoseWork<'a> {
    pub plan: PosePlan,
    /// The object planned.
    pub object: &'a Object,
    hand: &'a HandModel,
    body_to_world: Iso3,
    /// The scene, from the pose's first unit until [`PoseWork::release_scene`]: its
    /// world-frame surface samples and solver collider are most of a pose's memory, and a
    /// big run has hundreds of poses.
    scene: Mutex<Option<Arc<Scene<'a>>>>,
    pub candidates: SurfacePoints,
    pub cloud: CloudRecord,
    /// The camera views, ids `first_view`, `first_view + 1`, … (a view that saw nothing is
    /// left out).
    pub views: Vec<CloudRecord>,
    pub attempts: Vec<[u32; 3]>,
    /// The hand's span, for the neighbours' stage 3.
    pub span: HandSpan,
    /// The wrench QPs of stage 4, for the neighbours.
    pub qps: QpStage,
    /// Wall time of planning this pose, seconds.
    pub seconds: Real,
}

impl<'a> PoseWork<'a> {
    /// The pose's scene, built on first use (again, identically, after a release).
    pub fn scene(&self) -> Arc<Scene<'a>> {
        let mut slot = self.scene.lock().unwrap_or_else(PoisonError::into_inner);
        Arc::clone(slot.get_or_insert_with(|| {
            Arc::new(Scene::new(self.hand, self.object, self.body_to_world))
        }))
    }

    /// Drops the scene once no unit of the pose is left to run (units running keep theirs).
    pub fn release_scene(&self) {
        *self.scene.lock().unwrap_or_else(PoisonError::into_inner) = None;
    }
}

fn invalid(path: PathBuf, message: String) -> crate::Error {
    DatasetError::Invalid { path, message }.into()
}

/// Loads `sources` (on `pool`) for [`plan_poses`]: procedural meshes and mesh files pass the
/// validation of [`crate::geometry::mesh_io::load_mesh`], files load as `infer --mesh` does.
pub(super) fn load_objects(
    config: &GenConfig,
    sources: &[ObjectSource],
    pool: &rayon::ThreadPool,
) -> crate::Result<Vec<Object>> {
    pool.install(|| {
        use rayon::prelude::*;
        sources
            .par_iter()
            .map(|s| -> crate::Result<Object> {
                Ok(match s {
                    ObjectSource::Catalogue(n) => {
                        Object::from_catalogue(n, config.ycb_dir.as_deref())?
                    }
                    ObjectSource::Procedural { seed, index } => {
                        let shape = procedural_shape(*seed, *index);
                        validate(&shape.mesh)?;
                        shape.to_object()
                    }
                    ObjectSource::File(path) => Object::from_file(path, 1.0, None)?,
                })
            })
            .collect()
    })
}

/// Plans every (object, rest pose) of `objects` in order (cloud ids 0, 1, …) and the whole
/// [`Plan`] whose configuration record is `record`.
pub(super) fn plan_poses<'a>(
    config: &GenConfig,
    hand: &'a HandModel,
    objects: &'a [Object],
    record: serde_json::Value,
    pool: &rayon::ThreadPool,
    progress: &(dyn Fn(Progress) + Sync),
) -> crate::Result<(Vec<PoseWork<'a>>, Plan)> {
    let span = HandSpan::estimate(
        hand,
        config.span_samples,
        config.span_slack,
        named_seed(config.seed, "span", &hand.name, 0),
    );
    let mut poses = Vec::new();
    for o in objects {
        let rest = stable_rest_poses(&o.mesh, &o.com, &RestPoseConfig::default()).map_err(|e| {
            invalid(
                PathBuf::from(&o.mesh.source),
                format!("rest poses of {}: {e}", o.name),
            )
        })?;
        let k = config.rest_poses.unwrap_or(usize::MAX).min(rest.len());
        for (i, p) in rest.into_iter().take(k).enumerate() {
            poses.push((o, i, p));
        }
    }
    let total = poses.len();
    let mut work: Vec<PoseWork> = Vec::with_capacity(total);
    for (cloud_id, (o, i, p)) in poses.iter().enumerate() {
        // Views take the ids after every complete cloud, so complete clouds keep 0, 1, …
        let first_view = (total + cloud_id * config.views) as u32;
        let w = pool
            .install(|| plan_pose(config, hand, o, *i, p, (cloud_id as u32, first_view), &span))?;
        work.push(w);
        progress(Progress::Planned {
            done: cloud_id + 1,
            total,
        });
    }
    let plan = Plan {
        config: record,
        seed: config.seed,
        max_grasps_per_pose: config.max_grasps_per_pose,
        poses: work.iter().map(|w| w.plan.clone()).collect(),
    };
    Ok((work, plan))
}

/// Plans one pose (module docs of [`super`], stage 1).
#[allow(clippy::too_many_arguments)]
fn plan_pose<'a>(
    config: &GenConfig,
    hand: &'a HandModel,
    object: &'a Object,
    pose_index: usize,
    pose: &RestPose,
    (cloud_id, first_view): (u32, u32),
    span: &HandSpan,
) -> crate::Result<PoseWork<'a>> {
    let start = Instant::now();
    let name = object.name.as_str();
    let scene = Scene::new(hand, object, pose.body_to_world);
    let sample_err = |e: crate::geometry::sample::SampleError| {
        invalid(
            PathBuf::from(&object.mesh.source),
            format!("sampling {name}: {e}"),
        )
    };
    let candidates = sample_candidates(
        object,
        &pose.body_to_world,
        config.points,
        config.table_margin,
        named_seed(config.seed, "candidates", name, pose_index),
    )
    .map_err(sample_err)?;
    let cert = CertifyConfig::for_scene(&scene).with_options(&config.refine.certificate);
    let (candidates, unstable) = match config.patch_slack {
        Some(slack) => stable_candidates(
            &candidates,
            &object.sdf,
            &pose.body_to_world,
            &cert.patch,
            slack,
        ),
        None => (candidates, 0),
    };
    let (points, normals) = complete_cloud(
        object,
        &pose.body_to_world,
        config.cloud_points,
        named_seed(config.seed, "cloud", name, pose_index),
    )
    .map_err(sample_err)?;
    let cloud = CloudRecord {
        cloud_id,
        object: name.to_string(),
        rest_pose: pose_index,
        points,
        normals,
        camera: None,
    };
    let views = render_views(config, object, pose, pose_index, first_view);
    let (mut survivors, mut prune) = enumerate_triples(&candidates, span, &config.prune);
    let mut rng = ChaCha8Rng::seed_from_u64(named_seed(config.seed, "order", name, pose_index));
    survivors.shuffle(&mut rng);
    let qps = QpStage {
        prune: WrenchConfig {
            mu: config.prune.mu,
            ..WrenchConfig::dataset(scene.object_radius)
        },
        j_max: config.prune.j_max,
        certificate: cert.wrench,
        certificate_j: cert.wrench_tol.max_j,
    };
    let (attempts, qp_counts) = select_attempts(
        &survivors,
        &candidates,
        &scene.com_world,
        &qps,
        config
            .max_ik_per_pose
            .map(|m| m.saturating_mul(config.screen)),
    )?;
    drop(survivors);
    prune.add(&qp_counts);
    let units = attempts.len().div_ceil(config.unit_span()) as u32;
    let plan = PosePlan {
        cloud_id,
        object: name.to_string(),
        rest_pose: pose_index,
        probability: pose.probability,
        object_block: ObjectRecord {
            name: name.to_string(),
            mesh: object.mesh.source.clone(),
            mesh_to_object: PoseRecord::from_iso(&object.mesh_to_body),
            pose: PoseRecord::from_iso(&pose.body_to_world),
        },
        view_clouds: views.iter().map(|v| v.cloud_id).collect(),
        candidates: candidates.len(),
        unstable,
        prune,
        attempts: attempts.len() as u64,
        units,
    };
    Ok(PoseWork {
        plan,
        object,
        hand,
        body_to_world: pose.body_to_world,
        // Built again by the first unit: holding every pose's scene until then would cost
        // a big run ~0.3 MB per pose; building one takes milliseconds.
        scene: Mutex::new(None),
        candidates,
        cloud,
        views,
        attempts,
        span: span.clone(),
        qps,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The `config.views` camera views of `object` in `pose` ([`sample_cameras`] around its
/// centre of mass, [`render_object`]), each thinned to at most `cloud_points` points by an
/// even stride; ids from `first_view` on, in camera order.
fn render_views(
    config: &GenConfig,
    object: &Object,
    pose: &RestPose,
    pose_index: usize,
    first_view: u32,
) -> Vec<CloudRecord> {
    let name = object.name.as_str();
    let target = pose.body_to_world * object.com;
    let cameras = sample_cameras(
        &target,
        config.views,
        &config.view,
        named_seed(config.seed, "cameras", name, pose_index),
    );
    let mut views = Vec::new();
    for (k, camera) in cameras.iter().enumerate() {
        let seed = named_seed(config.seed, "view", name, pose_index * config.views + k);
        let Some(view) = render_object(
            object,
            &pose.body_to_world,
            camera,
            &config.view.intrinsics,
            seed,
        ) else {
            break;
        };
        if view.points.is_empty() {
            continue;
        }
        let stride = view.points.len().div_ceil(config.cloud_points);
        views.push(CloudRecord {
            cloud_id: first_view + views.len() as u32,
            object: name.to_string(),
            rest_pose: pose_index,
            points: view.points.iter().step_by(stride).copied().collect(),
            normals: view.normals.iter().step_by(stride).copied().collect(),
            camera: Some(PoseRecord::from_iso(camera)),
        });
    }
    views
}
