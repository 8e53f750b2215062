//! From a world-frame cloud and grasp to network inputs: point subset, centring, augmentation,
//! grouping indices, and the batch tensors.

use super::config::{CvaeConfig, Variant};
use super::pointnet2::LevelTensors;
use super::sampling::{ball_query, farthest_point_sample};
use crate::math::{Point3, Real, Vec3};
use burn::prelude::*;
use rand::seq::index::sample as sample_indices;
use rand::Rng;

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
