//! The robot hand: a URDF plus a fingertip spec, its configuration q, kinematics and collision.
//!
//! - [`model`]: the flat, validated hand model ([`HandModel`]), built from a URDF and a
//!   [`spec::FingertipSpec`]; the Allegro right hand is built in ([`HandModel::allegro_right`]).
//! - [`config`]: the configuration q ∈ R^(6+n) (R²² for the Allegro hand) and its retraction.
//! - [`kinematics`]: forward kinematics of every link and analytic Jacobians.
//! - [`collision`]: signed distances of the hand's collision shapes to an object and the table,
//!   with witness points and gradients with respect to q.
//! - [`shape_distance`]: exact distances to boxes and hulls, the distal boxes' fingertip cut.
//! - [`self_collision`]: signed distances between the hand's own shapes that no joint connects.

pub mod collision;
pub mod config;
pub mod kinematics;
pub mod model;
pub mod self_collision;
pub mod shape_distance;
pub mod spec;
mod urdf;

pub use config::HandConfig;
pub use kinematics::Kinematics;
pub use model::HandModel;

use std::path::PathBuf;

/// Why a hand model could not be loaded or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum HandError {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The URDF is not well-formed XML or not a URDF robot.
    #[error("{path}: malformed URDF: {message}")]
    UrdfParse {
        /// The file, or `builtin:<name>`.
        path: String,
        /// What the parser said.
        message: String,
    },
    /// The fingertip spec is not valid TOML or misses a field.
    #[error("{path}: malformed fingertip spec: {message}")]
    SpecParse {
        /// The file, or `builtin:<name>`.
        path: String,
        /// What the parser said.
        message: String,
    },
    /// The URDF or spec parses but describes something we cannot use.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file, or `builtin:<name>`.
        path: String,
        /// The element or field at fault, e.g. `joint joint_3 <limit>`.
        field: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A configuration does not fit the model.
    #[error("configuration: {0}")]
    Config(String),
}
