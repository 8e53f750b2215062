//! From a world-frame cloud and grasp to network inputs: point subset, centring, augmentation,
//! grouping indices, and the batch tensors; and the training set behind them: gen_dataset
//! MCAP files read into clouds and grasps, the train/validation split, each epoch's batches.

use super::config::{CvaeConfig, Variant};
use super::pointnet2::LevelTensors;
use super::sampling::{ball_query, farthest_point_sample};
use super::training::{TrainConfig, TrainError};
use crate::math::{Point3, Real, Vec3};
use burn::prelude::*;
use rand::seq::index::sample as sample_indices;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Three fingertip positions, thumb, index, middle, in metres.
pub type Fingertips = [[f32; 3]; 3];

/// A cloud in the network's frame: `num_points` points (centred, then augmented) and normals.
#[derive(Debug, Clone)]
pub struct NetCloud {
    /// Point positions, metres.
    pub points: Vec<[f32; 3]>,
    /// Unit normals.
    pub normals: Vec<[f32; 3]>,
}

/// Picks `n` of the cloud's points and centres them on their centroid.
///
/// With fewer than `n` points every point is kept and the rest are drawn again (with
/// replacement), which only duplicates points. Returns the centred cloud and the centroid (the
/// world position of the network frame's origin).
pub fn subsample_centred(
    points: &[Point3],
    normals: &[Vec3],
    n: usize,
    rng: &mut impl Rng,
) -> (NetCloud, [Real; 3]) {
    let idx: Vec<usize> = if points.len() >= n {
        let mut v = sample_indices(rng, points.len(), n).into_vec();
        v.sort_unstable();
        v
    } else {
        let mut v: Vec<usize> = (0..points.len()).collect();
        v.extend((points.len()..n).map(|_| rng.random_range(0..points.len())));
        v
    };
    let mut c = [0.0; 3];
    for &i in &idx {
        for (k, ck) in c.iter_mut().enumerate() {
            *ck += points[i][k];
        }
    }
    for ck in &mut c {
        *ck /= idx.len() as Real;
    }
    let pts = idx
        .iter()
        .map(|&i| {
            [
                (points[i].x - c[0]) as f32,
                (points[i].y - c[1]) as f32,
                (points[i].z - c[2]) as f32,
            ]
        })
        .collect();
    let nrm = idx
        .iter()
        .map(|&i| {
            [
                normals[i].x as f32,
                normals[i].y as f32,
                normals[i].z as f32,
            ]
        })
        .collect();
    (
        NetCloud {
            points: pts,
            normals: nrm,
        },
        c,
    )
}

/// A rigid augmentation in the centred frame: a yaw `ψ` about the vertical (the table normal)
/// then a horizontal shift, `x ↦ R_z(ψ) x + (s_x, s_y, 0)`. Applied to the cloud and its grasp
/// together, so the label stays on the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augmentation {
    /// Yaw in radians.
    pub yaw: f32,
    /// Horizontal shift in metres.
    pub shift: [f32; 2],
}

impl Augmentation {
    /// The identity.
    pub const NONE: Self = Self {
        yaw: 0.0,
        shift: [0.0, 0.0],
    };

    /// A uniform yaw in [−π, π) and a uniform shift in [−max_shift, max_shift]².
    pub fn random(max_shift: f32, rng: &mut impl Rng) -> Self {
        let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let s = max_shift.max(0.0);
        let shift = if s > 0.0 {
            [rng.random_range(-s..=s), rng.random_range(-s..=s)]
        } else {
            [0.0, 0.0]
        };
        Self { yaw, shift }
    }

    /// Rotates a direction (normals).
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.yaw.sin_cos();
        [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
    }

    /// Moves a point.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = self.rotate(p);
        [r[0] + self.shift[0], r[1] + self.shift[1], r[2]]
    }

    /// Moves a cloud in place.
    pub fn apply_cloud(&self, cloud: &mut NetCloud) {
        for p in &mut cloud.points {
            *p = self.apply(*p);
        }
        for n in &mut cloud.normals {
            *n = self.rotate(*n);
        }
    }
}

/// One level's grouping of one cloud: neighbour indices into the previous level's points and
/// scaled offsets.
#[derive(Debug, Clone)]
struct LevelGrouping {
    neighbours: Vec<usize>,
    offsets: Vec<f32>,
    prev_points: usize,
}

/// A cloud with its PointNet++ grouping precomputed (FPS and ball query, in plain Rust).
#[derive(Debug, Clone)]
pub struct GroupedCloud {
    /// The cloud in the network frame.
    pub cloud: NetCloud,
    levels: Vec<LevelGrouping>,
}

impl GroupedCloud {
    /// Runs FPS and ball query for every level of `config`.
    pub fn new(cloud: NetCloud, config: &CvaeConfig) -> Self {
        let mut xyz = cloud.points.clone();
        let mut levels = Vec::with_capacity(config.set_abstraction.len());
        for sa in &config.set_abstraction {
            let inv_r = 1.0 / sa.radius;
            match sa.centroids {
                Some(m) => {
                    let centres: Vec<[f32; 3]> = farthest_point_sample(&xyz, m)
                        .into_iter()
                        .map(|i| xyz[i])
                        .collect();
                    let neighbours = ball_query(&xyz, &centres, sa.radius, sa.samples);
                    let mut offsets = Vec::with_capacity(neighbours.len() * 3);
                    for (row, &j) in neighbours.iter().enumerate() {
                        let c = centres[row / sa.samples];
                        offsets.extend((0..3).map(|k| (xyz[j][k] - c[k]) * inv_r));
                    }
                    levels.push(LevelGrouping {
                        neighbours,
                        offsets,
                        prev_points: xyz.len(),
                    });
                    xyz = centres;
                }
                None => {
                    let offsets = xyz.iter().flat_map(|p| p.map(|v| v * inv_r)).collect();
                    levels.push(LevelGrouping {
                        neighbours: (0..xyz.len()).collect(),
                        offsets,
                        prev_points: xyz.len(),
                    });
                }
            }
        }
        Self { cloud, levels }
    }
}

/// The cloud side of a batch as tensors: stacked normals and per-level groupings.
#[derive(Debug, Clone)]
pub struct CloudTensors {
    /// `[clouds·N, 3]`.
    pub normals: Tensor<2>,
    /// One per set-abstraction level.
    pub levels: Vec<LevelTensors>,
}

impl CloudTensors {
    /// Stacks `clouds` (in order, repeats allowed) into batch tensors on `device`.
    pub fn new(clouds: &[&GroupedCloud], config: &CvaeConfig, device: &Device) -> Self {
        let n = config.num_points;
        let normals: Vec<f32> = clouds
            .iter()
            .flat_map(|c| c.cloud.normals.iter().flatten().copied())
            .collect();
        let normals = Tensor::from_data(TensorData::new(normals, [clouds.len() * n, 3]), device);
        let mut levels = Vec::with_capacity(config.set_abstraction.len());
        for (l, sa) in config.set_abstraction.iter().enumerate() {
            let global = sa.centroids.is_none();
            let first = &clouds[0].levels[l];
            let (centroids, samples) = match sa.centroids {
                Some(m) => (m, sa.samples),
                None => (1, first.prev_points),
            };
            let rows = centroids * samples;
            let mut idx = Vec::with_capacity(clouds.len() * rows);
            let mut off = Vec::with_capacity(clouds.len() * rows * 3);
            for (b, c) in clouds.iter().enumerate() {
                let g = &c.levels[l];
                idx.extend(g.neighbours.iter().map(|&j| (j + b * g.prev_points) as i64));
                off.extend_from_slice(&g.offsets);
            }
            let neighbours = (!global)
                .then(|| Tensor::from_data(TensorData::new(idx, [clouds.len() * rows]), device));
            let offsets = Tensor::from_data(TensorData::new(off, [clouds.len() * rows, 3]), device);
            levels.push(LevelTensors {
                neighbours,
                offsets,
                centroids,
                samples,
            });
        }
        Self { normals, levels }
    }
}

/// A batch: grouped clouds, the cloud of each grasp, the grasps in their cloud's network frame
/// (training only) and the standard-normal draws `ε` of the reparameterisation.
#[derive(Debug, Clone)]
pub struct Batch {
    /// The distinct cloud instances.
    pub clouds: Vec<GroupedCloud>,
    /// For each grasp (or latent sample), its index into `clouds`.
    pub cloud_of: Vec<usize>,
    /// Target fingertips per grasp, network frame, metres (empty at inference).
    pub grasps: Vec<Fingertips>,
    /// `[grasps × latent]` standard-normal draws, row-major.
    pub eps: Vec<f32>,
}

/// A batch as tensors for one variant.
#[derive(Debug, Clone)]
pub struct BatchTensors {
    /// The cloud side: one entry per grasp for [`Variant::PerGrasp`], per distinct cloud for
    /// [`Variant::SharedCloud`].
    pub clouds: CloudTensors,
    /// `[B]` row of each grasp in the cloud features (SharedCloud only).
    pub cloud_of: Tensor<1, Int>,
    /// `[B, 9]` targets, metres (absent at inference).
    pub grasps: Option<Tensor<2>>,
    /// `[B, latent]`.
    pub eps: Tensor<2>,
}

impl Batch {
    /// Number of grasps.
    pub fn len(&self) -> usize {
        self.cloud_of.len()
    }

    /// The batch cut into at most `parts` sub-batches of whole clouds, in order, each with
    /// about the same number of grasps (no sub-batch is empty). A cloud's grasps stay
    /// together, so SharedCloud's one pass per cloud is kept, and the rows of the sub-batches
    /// put together are the rows of `self`. Assumes the grasps of a cloud are contiguous, as
    /// [`build_batch`] makes them; otherwise the whole batch is one part.
    pub fn split(&self, parts: usize) -> Vec<Batch> {
        let contiguous = self
            .cloud_of
            .windows(2)
            .all(|w| w[1] == w[0] || w[1] == w[0] + 1)
            && self.cloud_of.first().is_none_or(|&c| c == 0);
        if parts <= 1 || self.clouds.len() < 2 || !contiguous {
            return vec![self.clone()];
        }
        let n = self.len();
        let parts = parts.min(self.clouds.len());
        let mut out = Vec::with_capacity(parts);
        let (mut first_row, mut first_cloud) = (0, 0);
        for k in 1..=parts {
            // End at the first cloud boundary at or past the k-th share of rows.
            let target = (n * k).div_ceil(parts);
            let mut end = first_row;
            while end < n && (end < target || self.cloud_of[end] == self.cloud_of[end - 1]) {
                end += 1;
            }
            if k == parts {
                end = n;
            }
            if end == first_row {
                continue;
            }
            let last_cloud = self.cloud_of[end - 1];
            let latent = self.eps.len() / n.max(1);
            out.push(Batch {
                clouds: self.clouds[first_cloud..=last_cloud].to_vec(),
                cloud_of: self.cloud_of[first_row..end]
                    .iter()
                    .map(|&c| c - first_cloud)
                    .collect(),
                grasps: if self.grasps.is_empty() {
                    Vec::new()
                } else {
                    self.grasps[first_row..end].to_vec()
                },
                eps: self.eps[first_row * latent..end * latent].to_vec(),
            });
            first_row = end;
            first_cloud = last_cloud + 1;
        }
        out
    }

    /// True for a batch without grasps.
    pub fn is_empty(&self) -> bool {
        self.cloud_of.is_empty()
    }

    /// Builds the tensors on `device`.
    pub fn to_tensors(&self, config: &CvaeConfig, device: &Device) -> BatchTensors {
        let b = self.len();
        let clouds: Vec<&GroupedCloud> = match config.variant {
            Variant::PerGrasp => self.cloud_of.iter().map(|&i| &self.clouds[i]).collect(),
            Variant::SharedCloud => self.clouds.iter().collect(),
        };
        let cloud_of = match config.variant {
            Variant::PerGrasp => (0..b as i64).collect::<Vec<_>>(),
            Variant::SharedCloud => self.cloud_of.iter().map(|&i| i as i64).collect(),
        };
        let grasps = (!self.grasps.is_empty()).then(|| {
            let g: Vec<f32> = self.grasps.iter().flatten().flatten().copied().collect();
            Tensor::from_data(TensorData::new(g, [b, 9]), device)
        });
        BatchTensors {
            clouds: CloudTensors::new(&clouds, config, device),
            cloud_of: Tensor::from_data(TensorData::new(cloud_of, [b]), device),
            grasps,
            eps: Tensor::from_data(
                TensorData::new(self.eps.clone(), [b, config.latent]),
                device,
            ),
        }
    }
}

/// `n` standard-normal draws (Box–Muller on the given generator, so they depend on its seed
/// alone).
pub fn standard_normal(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let u1: f64 = 1.0 - rng.random::<f64>();
        let u2: f64 = rng.random();
        let r = (-2.0 * u1.ln()).sqrt();
        let t = std::f64::consts::TAU * u2;
        out.push((r * t.cos()) as f32);
        out.push((r * t.sin()) as f32);
    }
    out.truncate(n);
    out
}

/// One cloud of the training data (world frame).
#[derive(Debug, Clone)]
pub struct TrainCloud {
    /// Catalogue name of the object, for `--holdout-object`.
    pub object: String,
    /// Points, metres.
    pub points: Vec<Point3>,
    /// Unit outward normals, one per point.
    pub normals: Vec<Vec3>,
}

/// One certified grasp: the index of its cloud and its contact points (thumb, index, middle).
#[derive(Debug, Clone)]
pub struct TrainGrasp {
    /// Index into [`TrainData::clouds`]: the complete cloud.
    pub cloud: usize,
    /// Indices of the camera views of the same object and rest pose; training draws the
    /// grasp's input among the complete cloud and these.
    pub views: Vec<usize>,
    /// Contact points, world frame, metres.
    pub contacts: [Point3; 3],
}

/// An in-memory training set.
#[derive(Debug, Clone, Default)]
pub struct TrainData {
    /// The clouds.
    pub clouds: Vec<TrainCloud>,
    /// The grasps.
    pub grasps: Vec<TrainGrasp>,
}

/// Reads gen_dataset MCAP files into one training set. Cloud ids are per file, so each
/// file's clouds are renumbered; a grasp whose cloud is missing is an error naming the file,
/// and so are files holding no grasp at all.
pub fn load_datasets(paths: &[PathBuf]) -> Result<TrainData, TrainError> {
    let mut data = TrainData::default();
    for path in paths {
        let ds = crate::dataset::read_dataset(path)?;
        let mut index = std::collections::HashMap::new();
        for c in ds.clouds {
            index.insert(c.cloud_id, data.clouds.len());
            data.clouds.push(TrainCloud {
                object: c.object,
                points: c.points,
                normals: c.normals,
            });
        }
        for (i, g) in ds.grasps.iter().enumerate() {
            let cloud = *index.get(&g.cloud_id).ok_or_else(|| {
                TrainError::Invalid(format!(
                    "{}: grasp {i} names cloud_id {} but the file has no such cloud; regenerate it with gen_dataset",
                    path.display(),
                    g.cloud_id
                ))
            })?;
            let views = g
                .view_clouds
                .iter()
                .map(|id| {
                    index.get(id).copied().ok_or_else(|| {
                        TrainError::Invalid(format!(
                            "{}: grasp {i} names view cloud {id} but the file has no such cloud; regenerate it with gen_dataset",
                            path.display()
                        ))
                    })
                })
                .collect::<Result<_, _>>()?;
            data.grasps.push(TrainGrasp {
                cloud,
                views,
                contacts: g.contact_points(),
            });
        }
    }
    if data.grasps.is_empty() {
        if let Some(path) = paths.first() {
            return Err(TrainError::Invalid(format!(
                "{}: no grasps in the dataset(s); run gen_dataset for longer",
                path.display()
            )));
        }
    }
    Ok(data)
}

/// Train/validation split: grasp indices.
#[derive(Debug, Clone)]
pub struct Split {
    /// Training grasps.
    pub train: Vec<usize>,
    /// Held-out grasps.
    pub val: Vec<usize>,
}

/// Splits by grasp (a seeded shuffle; `val_fraction` of them held out, at least one), or by
/// object with `holdout_object`.
pub fn split(data: &TrainData, config: &TrainConfig) -> Result<Split, TrainError> {
    let n = data.grasps.len();
    if let Some(object) = &config.holdout_object {
        let (val, train): (Vec<usize>, Vec<usize>) =
            (0..n).partition(|&i| &data.clouds[data.grasps[i].cloud].object == object);
        if val.is_empty() {
            let mut names: Vec<&str> = data.clouds.iter().map(|c| c.object.as_str()).collect();
            names.sort_unstable();
            names.dedup();
            return Err(TrainError::Invalid(format!(
                "--holdout-object {object}: no grasp of that object in the dataset (objects: {})",
                names.join(", ")
            )));
        }
        if train.is_empty() {
            return Err(TrainError::Invalid(format!(
                "--holdout-object {object}: every grasp is of that object, none is left to train on"
            )));
        }
        return Ok(Split { train, val });
    }
    if n < 2 {
        return Err(TrainError::Invalid(format!(
            "the dataset has {n} grasp(s); training needs at least 2 (one held out)"
        )));
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x5EED_5EED));
    let n_val = ((config.val_fraction * n as f64).round() as usize).clamp(1, n - 1);
    let val = idx[..n_val].to_vec();
    let train = idx[n_val..].to_vec();
    Ok(Split { train, val })
}

/// Each epoch's batches, as lists of grasp indices grouped by shared cloud instance.
pub(super) struct Plan {
    train: Vec<usize>,
    /// Training grasps grouped by cloud (for SharedCloud).
    by_cloud: Vec<Vec<usize>>,
    pub(super) steps_per_epoch: u64,
}

impl Plan {
    pub(super) fn new(data: &TrainData, train: &[usize], config: &TrainConfig) -> Self {
        let mut map: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for &g in train {
            map.entry(data.grasps[g].cloud).or_default().push(g);
        }
        let by_cloud: Vec<Vec<usize>> = map.into_values().collect();
        let steps_per_epoch = match config.cvae.variant {
            Variant::PerGrasp => train.len().div_ceil(config.batch),
            Variant::SharedCloud => {
                let chunks: usize = by_cloud
                    .iter()
                    .map(|g| g.len().div_ceil(config.grasps_per_cloud))
                    .sum();
                chunks.div_ceil(config.batch / config.grasps_per_cloud)
            }
        } as u64;
        Self {
            train: train.to_vec(),
            by_cloud,
            steps_per_epoch: steps_per_epoch.max(1),
        }
    }

    /// The batches of `epoch`: each batch a list of groups sharing one cloud instance.
    pub(super) fn epoch(&self, epoch: u64, config: &TrainConfig) -> Vec<Vec<Vec<usize>>> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(epoch.wrapping_mul(2) + 1);
        match config.cvae.variant {
            Variant::PerGrasp => {
                let mut order = self.train.clone();
                order.shuffle(&mut rng);
                order
                    .chunks(config.batch)
                    .map(|b| b.iter().map(|&g| vec![g]).collect())
                    .collect()
            }
            Variant::SharedCloud => {
                let mut chunks = Vec::new();
                for grasps in &self.by_cloud {
                    let mut g = grasps.clone();
                    g.shuffle(&mut rng);
                    chunks.extend(g.chunks(config.grasps_per_cloud).map(<[usize]>::to_vec));
                }
                chunks.shuffle(&mut rng);
                chunks
                    .chunks(config.batch / config.grasps_per_cloud)
                    .map(<[Vec<usize>]>::to_vec)
                    .collect()
            }
        }
    }
}

/// Grasp contacts in a cloud instance's network frame: minus the centroid, then augmented.
fn grasp_in_frame(contacts: &[Point3; 3], centroid: &[f64; 3], aug: &Augmentation) -> Fingertips {
    contacts.map(|p| {
        aug.apply([
            (p.x - centroid[0]) as f32,
            (p.y - centroid[1]) as f32,
            (p.z - centroid[2]) as f32,
        ])
    })
}

/// Builds one training batch: each group of grasp indices (all of one cloud) gets one cloud
/// instance (subset, centring, augmentation); every grasp gets its `ε`.
pub fn build_batch(
    data: &TrainData,
    groups: &[Vec<usize>],
    config: &TrainConfig,
    rng: &mut ChaCha8Rng,
) -> Batch {
    assemble_batch(data, groups, config, rng, true)
}

/// One batch of `groups`: with `augment`, a random yaw and shift per cloud instance and a random
/// `ε` per grasp (training); without, the plain centred clouds and `ε = 0`, i.e. `z = μ`
/// (validation).
fn assemble_batch(
    data: &TrainData,
    groups: &[Vec<usize>],
    config: &TrainConfig,
    rng: &mut ChaCha8Rng,
    augment: bool,
) -> Batch {
    let cfg = &config.cvae;
    let mut batch = Batch {
        clouds: Vec::new(),
        cloud_of: Vec::new(),
        grasps: Vec::new(),
        eps: Vec::new(),
    };
    for group in groups {
        // A group shares one pose, so one draw among its complete cloud and views serves it
        // (validation always takes the complete cloud).
        let first = &data.grasps[group[0]];
        let pick = if augment && !first.views.is_empty() {
            rng.random_range(0..=first.views.len())
        } else {
            0
        };
        let cloud = &data.clouds[if pick == 0 {
            first.cloud
        } else {
            first.views[pick - 1]
        }];
        let (mut net_cloud, centroid) =
            subsample_centred(&cloud.points, &cloud.normals, cfg.num_points, rng);
        let aug = if augment {
            let aug = Augmentation::random(config.max_shift, rng);
            aug.apply_cloud(&mut net_cloud);
            aug
        } else {
            Augmentation::NONE
        };
        let k = batch.clouds.len();
        batch.clouds.push(GroupedCloud::new(net_cloud, cfg));
        for &g in group {
            batch.cloud_of.push(k);
            batch
                .grasps
                .push(grasp_in_frame(&data.grasps[g].contacts, &centroid, &aug));
        }
    }
    batch.eps = if augment {
        standard_normal(batch.len() * cfg.latent, rng)
    } else {
        vec![0.0; batch.len() * cfg.latent]
    };
    batch
}

/// The fixed validation batches: one un-augmented cloud instance per cloud, `z = μ`.
pub(super) fn validation_batches(
    data: &TrainData,
    val: &[usize],
    config: &TrainConfig,
) -> Vec<Batch> {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(0);
    let mut chosen = val.to_vec();
    if chosen.len() > config.val_max {
        chosen.shuffle(&mut rng);
        chosen.truncate(config.val_max);
    }
    let mut map: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for g in chosen {
        map.entry(data.grasps[g].cloud).or_default().push(g);
    }
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (_, grasps) in map {
        groups.extend(grasps.chunks(config.batch).map(<[usize]>::to_vec));
    }
    // Pack whole groups into batches of at most `batch` grasps.
    let mut batches = Vec::new();
    let mut current: Vec<Vec<usize>> = Vec::new();
    let mut size = 0;
    for g in groups {
        if size + g.len() > config.batch && !current.is_empty() {
            batches.push(assemble_batch(data, &current, config, &mut rng, false));
            current.clear();
            size = 0;
        }
        size += g.len();
        current.push(g);
    }
    if !current.is_empty() {
        batches.push(assemble_batch(data, &current, config, &mut rng, false));
    }
    batches
}
