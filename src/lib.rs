//! # dexgrasp
//!
//! Diverse, physically certified grasps for a multi-fingered hand from an object's point cloud,
//! after *Learning Diverse and Physically Feasible Dexterous Grasps with Generative Model and
//! Bilevel Optimization* (CoRL 2022).
//!
//! | module | concept |
//! |---|---|
//! | [`dataset`] | the certified grasp dataset: records, MCAP file, generation |
//! | [`geometry`] | meshes, the YCB catalogue, signed distance, surface sampling, rest poses |
//! | [`hand`] | URDF hand models, configuration q ∈ R²², kinematics, Jacobians, collision |
//! | [`math`] | scalar and vector aliases, nalgebra ↔ glam at the parry boundary |
//! | [`viz`] | a grasp's posed scene as a Foxglove MCAP file or software-rendered PNGs |
//! | [`model`] | the PointNet++ CVAE that proposes fingertip contacts (burn) |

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
pub mod pipeline;
pub mod seed;
pub mod viz;
pub mod wrench;

pub use error::{Error, Result};
