//! The crate's error type. Each module has its own `thiserror` enum; this one folds them.

/// Any error of the dexgrasp library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Loading or validating a mesh failed.
    #[error(transparent)]
    Mesh(#[from] crate::geometry::mesh_io::MeshError),
    /// Loading or validating a point cloud failed.
    #[error(transparent)]
    Cloud(#[from] crate::geometry::cloud::CloudError),
    /// Sampling points on a surface failed.
    #[error(transparent)]
    Sample(#[from] crate::geometry::sample::SampleError),
    /// An object name is not in the catalogue.
    #[error(transparent)]
    Catalogue(#[from] crate::geometry::catalogue::CatalogueError),
    /// Building an object (mesh, name or mass) failed.
    #[error(transparent)]
    Object(#[from] crate::geometry::object::ObjectError),
    /// Loading or using a hand model failed.
    #[error(transparent)]
    Hand(#[from] crate::hand::HandError),
    /// IK or the bilevel step got bad input.
    #[error(transparent)]
    Optimisation(#[from] crate::optimisation::OptimisationError),
    /// The wrench QP got bad input or failed.
    #[error(transparent)]
    Wrench(#[from] crate::wrench::WrenchError),
    /// A grasp-quality metric got bad input.
    #[error(transparent)]
    Metric(#[from] crate::wrench::metrics::MetricError),
    /// Writing or reading a `dexgrasp.grasps/1` file failed.
    #[error(transparent)]
    GraspsFile(#[from] crate::grasp::json::GraspsFileError),
    /// Writing, reading or generating a dataset failed.
    #[error(transparent)]
    Dataset(#[from] crate::dataset::DatasetError),
    /// A diversity measure got bad input.
    #[error(transparent)]
    Diversity(#[from] crate::grasp::diversity::DiversityError),
    /// Building, writing or rendering a grasp scene failed.
    #[error(transparent)]
    Viz(#[from] crate::viz::VizError),
    /// Loading, saving or running the CVAE failed.
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
    /// Training the CVAE failed.
    #[error(transparent)]
    Train(#[from] crate::model::TrainError),
}

/// `Result` with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
