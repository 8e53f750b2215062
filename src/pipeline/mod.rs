//! The binaries' jobs as library functions: a stage config in, a report out.

pub mod gen_dataset;
pub mod infer;
pub mod plan_grasps;
pub mod proposers;
pub mod refine_contacts;
pub mod view;
