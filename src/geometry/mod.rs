//! Object geometry: meshes, point clouds, the YCB catalogue, signed distance, surface
//! sampling, rest poses, and the stable contact normal over a pad's patch ([`patch`]).

pub mod cache;
pub mod camera;
pub mod catalogue;
pub mod cloud;
pub mod field;
pub mod mesh;
pub mod mesh_io;
pub mod object;
pub mod patch;
pub mod point_grid;
pub mod primitives;
pub mod procedural;
pub mod rest_pose;
pub mod sample;
pub mod sdf;
pub mod sdf_grid;
pub mod topology;

pub use cloud::{CloudError, PointCloud};
pub use mesh::{Mesh, MeshDefect};
pub use object::Object;
