//! # dexgrasp
//!
//! Diverse, physically certified grasps for a multi-fingered hand from an object's point cloud,
//! after *Learning Diverse and Physically Feasible Dexterous Grasps with Generative Model and
//! Bilevel Optimization* (CoRL 2022).
//!
//! A PointNet++ conditional VAE ([`model`]) proposes thumb, index and middle fingertip
//! contacts from a cloud; each proposal is projected onto the surface, solved by IK and refined
//! by the bilevel optimisation ([`optimisation`]: an upper-level NLP over the 22-D hand
//! configuration, the lower-level wrench QP J(q) of [`wrench`]); [`grasp::certify`] then
//! recomputes every constraint from the final configuration alone. [`pipeline`] holds the jobs
//! of the binaries `gen_dataset`, `train`, `infer` and `view`, which only parse arguments.
//!
//! ```sh
//! cargo run --release --bin infer -- --object 005_tomato_soup_can --grasps 5 --out grasps.json
//! cargo test --release --locked
//! ```
//!
//! | module | concept |
//! |---|---|
//! | [`geometry`] | meshes, point clouds and their fitted surface, the YCB catalogue, signed distance, sampling, rest poses |
//! | [`hand`] | URDF hand models and fingertip specs, configuration q ∈ R²², kinematics, Jacobians, collision |
//! | [`wrench`] | friction cones, the wrench QP J (Eq. 2 and 5), its gradients, metrics, the wrench certificate |
//! | [`optimisation`] | projection onto the surface, IK, the bilevel step (Eq. 6) |
//! | [`grasp`] | a posed scene, certification from q alone, the `grasps.json` format, diversity |
//! | [`dataset`] | the certified grasp dataset: records, MCAP file, candidates, triples, work units |
//! | [`model`] | the PointNet++ CVAE that proposes fingertip contacts (burn): model, data, training, inference |
//! | [`viz`] | a grasp's posed scene as a Foxglove MCAP file or software-rendered PNGs, plots |
//! | [`pipeline`] | the binaries' jobs: config in, report out |
//! | [`cli`] | argument groups of the binaries and their conversion to pipeline configs |
//! | [`seed`] | independent, reproducible random streams |
//! | [`parallel`] | an ordered parallel map that stops when the caller has enough |
//! | [`atomic_file`] | outputs written to a temporary file, then renamed |
//! | [`math`] | scalar and vector aliases, nalgebra ↔ glam at the parry boundary |
//! | [`error`] | the crate error that module errors fold into |
//!
//! ## Features
//!
//! - `gpu` (off by default, not built by CI): burn's wgpu backend (Vulkan, Metal or DX12) for
//!   `train --device gpu`. Without it the model runs on burn's pure-Rust CPU backend `flex`.

pub mod atomic_file;
pub mod cli;
pub mod dataset;
pub mod error;
pub mod geometry;
pub mod grasp;
pub mod hand;
pub mod math;
pub mod model;
pub mod optimisation;
pub mod parallel;
pub mod pipeline;
pub mod seed;
pub mod viz;
pub mod wrench;

pub use error::{Error, Result};
