//! The network's shape, saved as `config.json` beside the weights and read back by
//! [`Proposer::load`](super::Proposer::load).

use serde::{Deserialize, Serialize};

/// Why a [`CvaeConfig`] cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct ModelConfigError {
    /// The field at fault, e.g. `set_abstraction[1].radius`.
    pub field: String,
    /// What is wrong, naming the field.
    pub message: String,
}

/// One PointNet++ set-abstraction level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetAbstractionConfig {
    /// Number of centroids picked by farthest-point sampling; `None` groups all points into
    /// one (the global level).
    pub centroids: Option<usize>,
    /// Ball-query radius in metres; for the global level, the length that scales the
    /// coordinates.
    pub radius: f32,
    /// Neighbours per centroid (ignored by the global level, which takes every point).
    pub samples: usize,
    /// Widths of the shared MLP.
    pub mlp: Vec<usize>,
}

/// The dataset's default cloud size (`gen_dataset --cloud-points`), which every shipped model
/// observes.
pub const DEFAULT_OBSERVED_POINTS: usize = 2048;

fn default_observed_points() -> usize {
    DEFAULT_OBSERVED_POINTS
}

fn is_default_observed_points(n: &usize) -> bool {
    *n == DEFAULT_OBSERVED_POINTS
}

/// Which network structure the CVAE uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The original structure: encoder and decoder each run their own PointNet++ on the cloud,
    /// with the grasp (encoder) or the latent (decoder) appended to every point's features.
    PerGrasp,
    /// One PointNet++ pass per cloud gives a global feature; the encoder and decoder are MLPs on
    /// that feature concatenated with the grasp or the latent. The cloud pass is shared by all
    /// grasps of a batch that come from the same cloud.
    SharedCloud,
}

/// The CVAE's hyper-parameters (paper §3.3.2 and the original code).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvaeConfig {
    /// Network structure.
    pub variant: Variant,
    /// Points fed to the network (a subset of the cloud, centred on its centroid).
    pub num_points: usize,
    /// Points in the cloud the network observes at inference, of which `num_points` are fed
    /// to it: the dataset's cloud size. Files without it (all written before it existed) get
    /// [`DEFAULT_OBSERVED_POINTS`]; it is written only when it differs, so they stay as
    /// they were.
    #[serde(
        default = "default_observed_points",
        skip_serializing_if = "is_default_observed_points"
    )]
    pub observed_points: usize,
    /// Latent size.
    pub latent: usize,
    /// The set-abstraction levels, the last one global.
    pub set_abstraction: Vec<SetAbstractionConfig>,
    /// Widths of the fully connected layers after the global feature.
    pub fc: Vec<usize>,
    /// Length in metres that scales grasp coordinates fed to the encoder and the decoder's
    /// output (the network works in units of this length).
    pub length_scale: f32,
    /// Layer-normalisation epsilon.
    pub norm_epsilon: f64,
}

impl Default for CvaeConfig {
    /// The paper's model: SA(128, 0.02 m, 64, [32, 32, 64]), SA(32, 0.04 m, 128, [64, 64, 128]),
    /// SA(global, [128, 128, 256]), FC 256 → 512 → 512, latent 3, 1024 points.
    fn default() -> Self {
        Self {
            variant: Variant::PerGrasp,
            num_points: 1024,
            observed_points: DEFAULT_OBSERVED_POINTS,
            latent: 3,
            set_abstraction: vec![
                SetAbstractionConfig {
                    centroids: Some(128),
                    radius: 0.02,
                    samples: 64,
                    mlp: vec![32, 32, 64],
                },
                SetAbstractionConfig {
                    centroids: Some(32),
                    radius: 0.04,
                    samples: 128,
                    mlp: vec![64, 64, 128],
                },
                SetAbstractionConfig {
                    centroids: None,
                    radius: 0.1,
                    samples: 0,
                    mlp: vec![128, 128, 256],
                },
            ],
            fc: vec![512, 512],
            length_scale: 0.1,
            norm_epsilon: 1e-5,
        }
    }
}

impl CvaeConfig {
    /// A much smaller network of the same structure, for tests.
    pub fn tiny(variant: Variant) -> Self {
        Self {
            variant,
            num_points: 128,
            observed_points: DEFAULT_OBSERVED_POINTS,
            latent: 3,
            set_abstraction: vec![
                SetAbstractionConfig {
                    centroids: Some(32),
                    radius: 0.03,
                    samples: 16,
                    mlp: vec![16, 16],
                },
                SetAbstractionConfig {
                    centroids: Some(8),
                    radius: 0.06,
                    samples: 16,
                    mlp: vec![16, 32],
                },
                SetAbstractionConfig {
                    centroids: None,
                    radius: 0.1,
                    samples: 0,
                    mlp: vec![32, 32],
                },
            ],
            fc: vec![32, 32],
            length_scale: 0.1,
            norm_epsilon: 1e-5,
        }
    }

    /// Checks the shape is usable; the message names the field.
    pub fn validate(&self) -> Result<(), ModelConfigError> {
        let err = |field: String, message: String| Err(ModelConfigError { field, message });
        if self.num_points == 0 {
            return err("num_points".into(), "num_points must be positive".into());
        }
        if self.latent == 0 {
            return err("latent".into(), "latent must be positive".into());
        }
        if self.set_abstraction.is_empty() {
            return err(
                "set_abstraction".into(),
                "set_abstraction needs at least the global level".into(),
            );
        }
        let last = self.set_abstraction.len() - 1;
        let mut n = self.num_points;
        for (i, sa) in self.set_abstraction.iter().enumerate() {
            if sa.mlp.is_empty() || sa.mlp.contains(&0) {
                return err(
                    format!("set_abstraction[{i}].mlp"),
                    format!("set_abstraction[{i}].mlp must be non-empty positive widths"),
                );
            }
            if !(sa.radius.is_finite() && sa.radius > 0.0) {
                return err(
                    format!("set_abstraction[{i}].radius"),
                    format!("set_abstraction[{i}].radius must be a positive length in metres"),
                );
            }
            match sa.centroids {
                None if i != last => {
                    return err(
                        format!("set_abstraction[{i}].centroids"),
                        format!("set_abstraction[{i}]: only the last level may be global"),
                    )
                }
                Some(_) if i == last => {
                    return err(
                        format!("set_abstraction[{i}].centroids"),
                        format!(
                            "set_abstraction[{i}]: the last level must be global (centroids: null)"
                        ),
                    )
                }
                Some(c) => {
                    if c == 0 || c > n || sa.samples == 0 {
                        return err(
                            format!("set_abstraction[{i}].centroids"),
                            format!(
                            "set_abstraction[{i}]: centroids must be in 1..={n} and samples positive"
                        ));
                    }
                    n = c;
                }
                None => {}
            }
        }
        if self.fc.is_empty() || self.fc.contains(&0) {
            return err("fc".into(), "fc must be non-empty positive widths".into());
        }
        if !(self.length_scale.is_finite() && self.length_scale > 0.0) {
            return err(
                "length_scale".into(),
                "length_scale must be a positive length in metres".into(),
            );
        }
        Ok(())
    }

    /// Width of the global cloud feature.
    pub fn global_width(&self) -> usize {
        *self
            .set_abstraction
            .last()
            .and_then(|s| s.mlp.last())
            .unwrap_or(&0)
    }
}
