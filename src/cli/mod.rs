//! Argument groups shared by the binaries, and the small amount of glue that turns them into
//! library objects. The binaries themselves only parse and call.

pub mod gen_dataset;
pub mod infer;
pub mod train;
pub mod view;

use crate::geometry::cache::DerivedCache;
use crate::geometry::object::{Object, ObjectError};
use crate::grasp::certify::{
    CertifyOptions, DEFAULT_FRICTION, DEFAULT_GRIP_FORCE, DEFAULT_MIN_MARGIN,
};
use crate::hand::{HandError, HandModel};
use crate::math::Real;
use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;

/// Which object to grasp.
#[derive(Args, Debug, Clone)]
pub struct ObjectArgs {
    /// A catalogue object: 003_cracker_box, 004_sugar_box, 005_tomato_soup_can,
    /// 006_mustard_bottle, 009_gelatin_box or 010_potted_meat_can (short names such as
    /// `mustard_bottle` work too). Without --ycb-dir a built-in shape of the object's true
    /// dimensions is used.
    #[arg(long, default_value = "006_mustard_bottle", conflicts_with = "mesh")]
    pub object: String,
    /// Folder of real YCB scans `NAME_textured.obj` (e.g. ../shared/assets/ycb/meshes).
    #[arg(long, value_name = "DIR")]
    pub ycb_dir: Option<PathBuf>,
    /// Any triangle mesh (OBJ, STL or PLY) instead of a catalogue object; its file frame is
    /// the body frame.
    #[arg(long, value_name = "FILE", group = "object_file")]
    pub mesh: Option<PathBuf>,
    /// A point cloud of the object standing on the table (PLY, PCD or `x y z [nx ny nz]`
    /// text; world frame, metres, table top at z = 0) instead of a mesh: normals are estimated
    /// when absent and the planner works on a surface fitted to the points: for a complete
    /// cloud a closed mesh of it, and contacts only where the points bear the surface out.
    #[arg(
        long,
        value_name = "FILE",
        group = "object_file",
        conflicts_with = "object"
    )]
    pub cloud: Option<PathBuf>,
    /// Factor applied to --mesh or --cloud coordinates to get metres (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0, requires = "object_file", value_parser = positive_real)]
    pub scale: Real,
    /// Mass of a --mesh or --cloud object in kg (a cloud's default: 500 kg/m³ × its volume).
    #[arg(long, requires = "object_file", value_parser = positive_real)]
    pub mass: Option<Real>,
    /// The camera a --cloud was seen from, "x y z" (metres, world frame): the cloud is one
    /// view, the hand stays out of the space hidden behind it and the contacts lie on what
    /// was seen. Default: estimated from the normals (0.5 m out along their mean), the cloud
    /// taken as one view when 90 % of them face that point, else as a whole surface.
    #[arg(long, value_name = "X Y Z", requires = "cloud", value_parser = parse_camera, allow_hyphen_values = true)]
    pub camera: Option<crate::math::Point3>,
    /// Folder where the set-up keeps what it derives from a mesh alone (the solvers'
    /// signed-distance grid and the clearance tests' surface samples, about 6 MB for a
    /// scan), so that a later run on the same mesh reads them back in milliseconds instead
    /// of building them for about a second. Entries are checked when read and the oldest
    /// removed beyond 1 GiB. Default: $DEXGRASP_CACHE, else `dexgrasp` in the platform's
    /// cache folder (~/.cache/dexgrasp on Linux).
    #[arg(long, value_name = "DIR", conflicts_with = "no_cache")]
    pub cache_dir: Option<PathBuf>,
    /// Build the grid and the samples on every run and keep nothing (as DEXGRASP_CACHE=off).
    #[arg(long)]
    pub no_cache: bool,
}

/// A `value_parser` for a camera position "x y z": three finite numbers, metres (commas
/// allowed between them).
pub fn parse_camera(s: &str) -> Result<crate::math::Point3, FlagValueError> {
    let v: Vec<Real> = s
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(str::parse::<Real>)
        .collect::<Result<_, _>>()
        .map_err(|e| format!("`{s}`: {e}; give the camera position as \"x y z\" in metres"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(crate::math::Point3::new(x, y, z)),
        _ => Err(format!(
            "`{s}`: expected three finite numbers \"x y z\" (metres, world frame), e.g. --camera \"0.35 0 0.4\""
        )
        .into()),
    }
}

impl ObjectArgs {
    /// Loads the selected object, with the store of [`ObjectArgs::cache`].
    pub fn load(&self) -> Result<Object, ObjectError> {
        let object = self.load_object()?;
        Ok(match self.cache() {
            Some(cache) => object.with_derived_cache(Arc::new(cache)),
            None => object,
        })
    }

    /// The store of derived data these flags ask for: --cache-dir, else none with
    /// --no-cache, else [`DerivedCache::default_dir`].
    pub fn cache(&self) -> Option<DerivedCache> {
        if self.no_cache {
            return None;
        }
        self.cache_dir
            .clone()
            .or_else(DerivedCache::default_dir)
            .map(DerivedCache::new)
    }

    fn load_object(&self) -> Result<Object, ObjectError> {
        match (&self.mesh, &self.cloud) {
            (Some(path), _) => Object::from_file(path, self.scale, self.mass),
            (None, Some(path)) => {
                let cloud = crate::geometry::cloud::load_cloud(path, self.scale)?;
                let name = path
                    .file_stem()
                    .map_or_else(|| "cloud".into(), |s| s.to_string_lossy().into_owned());
                Object::from_view(
                    name,
                    cloud,
                    self.camera,
                    self.mass,
                    Default::default(),
                    &Default::default(),
                )
            }
            (None, None) => Object::from_catalogue(&self.object, self.ycb_dir.as_deref()),
        }
    }

    /// True when the object is a point cloud in the world frame (no rest pose to choose).
    pub fn is_cloud(&self) -> bool {
        self.mesh.is_none() && self.cloud.is_some()
    }
}

/// The certificate's physical settings, shared by `infer` and `gen_dataset`.
#[derive(Args, Debug, Clone)]
pub struct CertifyArgs {
    /// Friction coefficient μ grasps are certified with: the friction cone of the wrench QP,
    /// of the disturbance margin and of the written forces (and gen_dataset's QP pruning).
    /// Written into every output.
    #[arg(long, value_name = "MU", default_value_t = DEFAULT_FRICTION, value_parser = positive_real)]
    pub friction: f64,
    /// Total normal force of the contact forces written for each grasp, newtons.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_GRIP_FORCE, value_parser = positive_real)]
    pub grip_force: f64,
    /// Smallest disturbance margin certified: the force a grasp resists in the weakest of
    /// ±x, ±y, ±z, per newton of total normal force (0 turns the check off). Near the
    /// friction at which an object first admits a grasp every margin is small: a regular
    /// tetrahedron resting on a face, pressed on its three upper faces, resists at most
    /// 2√2/3·μ − 1/3 towards the table, which reaches 0.01 only at μ ≈ 0.364.
    #[arg(long, value_name = "M", default_value_t = DEFAULT_MIN_MARGIN, value_parser = non_negative_real)]
    pub min_margin: f64,
}

impl CertifyArgs {
    /// The options these flags give.
    pub fn options(&self) -> CertifyOptions {
        CertifyOptions {
            friction: self.friction,
            grip_force: self.grip_force,
            min_margin: self.min_margin,
        }
    }
}

/// Which hand to plan for.
#[derive(Args, Debug, Clone)]
pub struct HandArgs {
    /// A fingertip spec (TOML) whose `urdf` field names the hand's URDF; default: the
    /// built-in Allegro right hand.
    #[arg(long, value_name = "SPEC")]
    pub hand: Option<PathBuf>,
    /// A URDF to use with --hand instead of the one the spec names.
    #[arg(long, value_name = "FILE", requires = "hand")]
    pub urdf: Option<PathBuf>,
}

impl HandArgs {
    /// Loads the selected hand.
    pub fn load(&self) -> Result<HandModel, HandError> {
        match (&self.hand, &self.urdf) {
            (Some(spec), Some(urdf)) => HandModel::from_files(urdf, spec),
            (Some(spec), None) => HandModel::from_spec_file(spec),
            (None, _) => Ok(HandModel::allegro_right()),
        }
    }
}

/// Sets up `tracing` on stderr; `RUST_LOG` overrides the default `info` level.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// The exit codes of every binary, shown at the end of each `--help`.
pub const EXIT_CODES_HELP: &str = "Exit codes: 0 done; 2 bad input or usage (the message \
names the file or flag and the fix); 3 ran but found no grasp within the budget; 1 anything \
else (e.g. an output that could not be written, a failed gen_dataset unit).";

/// Exit code of a finished run that did what was asked.
pub const EXIT_DONE: u8 = 0;
/// Exit code of anything that is neither done, bad input nor no grasp: an output that could not
/// be written, an internal failure, a failed gen_dataset unit.
pub const EXIT_OTHER: u8 = 1;
/// Exit code of bad input or usage: an unreadable or malformed file, an unknown name, an
/// invalid flag value.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code of a run that finished but found no grasp within its budget.
pub const EXIT_NO_GRASP: u8 = 3;

/// Marks an error as caused by the input (exit 2) where its type alone cannot say, e.g. an
/// I/O error while reading a file the user named. Display and source are the inner error's.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct BadInput(#[from] pub anyhow::Error);

/// Wraps `e` as [`BadInput`]: for `map_err` on the steps that only read what the user gave.
pub fn bad_input(e: impl Into<anyhow::Error>) -> anyhow::Error {
    BadInput(e.into()).into()
}

/// The exit code of a run that failed with `e`: [`EXIT_BAD_INPUT`] when a cause in its chain
/// is the input's fault, else [`EXIT_OTHER`].
///
/// The first cause of a known type decides, so that e.g. a write error inside a pipeline error
/// stays 1. Each type is matched by variant because `#[error(transparent)]` variants hide
/// their inner error from the `source()` chain.
pub fn exit_code_of(e: &anyhow::Error) -> u8 {
    e.chain().find_map(classify).map_or(
        EXIT_OTHER,
        |input| if input { EXIT_BAD_INPUT } else { EXIT_OTHER },
    )
}

/// `Some(true)`: the input's fault; `Some(false)`: not; `None`: a type this does not know.
fn classify(e: &(dyn std::error::Error + 'static)) -> Option<bool> {
    use crate::dataset::{ConfigError, DatasetError};
    use crate::geometry::{catalogue::CatalogueError, cloud::CloudError, mesh_io::MeshError};
    use crate::grasp::json::GraspsFileError;
    use crate::model::{config::ModelConfigError, ModelError, TrainError};
    use crate::pipeline::infer::InferError;
    use crate::pipeline::view::ViewError;
    fn grasps_file(e: &GraspsFileError) -> bool {
        // Io and Serialize come from writing; reading is wrapped by ViewError::File.
        matches!(
            e,
            GraspsFileError::Parse { .. } | GraspsFileError::Invalid { .. }
        )
    }
    fn dataset(e: &DatasetError) -> bool {
        !matches!(e, DatasetError::Io { .. })
    }
    fn model(e: &ModelError) -> bool {
        !matches!(e, ModelError::Io { .. })
    }
    fn train(e: &TrainError) -> bool {
        match e {
            TrainError::Model(m) => model(m),
            TrainError::Dataset(d) => dataset(d),
            _ => true,
        }
    }
    fn library(e: &crate::Error) -> bool {
        use crate::Error as E;
        match e {
            E::Mesh(_) | E::Cloud(_) | E::Catalogue(_) | E::Object(_) | E::Hand(_) => true,
            E::GraspsFile(g) => grasps_file(g),
            E::Dataset(d) => dataset(d),
            E::Model(m) => model(m),
            E::Train(t) => train(t),
            _ => false,
        }
    }
    macro_rules! always {
        ($($t:ty),*) => {
            $(if e.downcast_ref::<$t>().is_some() {
                return Some(true);
            })*
        };
    }
    always!(
        BadInput,
        ArgsError,
        ParseError,
        ConfigError,
        ObjectError,
        HandError,
        MeshError,
        CloudError,
        CatalogueError,
        ModelConfigError,
        clap::Error
    );
    if let Some(e) = e.downcast_ref::<InferError>() {
        return Some(match e {
            InferError::Pipeline(p) => library(p),
            _ => true,
        });
    }
    if let Some(e) = e.downcast_ref::<ViewError>() {
        return Some(!matches!(e, ViewError::Frame { .. } | ViewError::Viz(_)));
    }
    if let Some(e) = e.downcast_ref::<crate::Error>() {
        return Some(library(e));
    }
    if let Some(e) = e.downcast_ref::<GraspsFileError>() {
        return Some(grasps_file(e));
    }
    if let Some(e) = e.downcast_ref::<DatasetError>() {
        return Some(dataset(e));
    }
    if let Some(e) = e.downcast_ref::<TrainError>() {
        return Some(train(e));
    }
    if let Some(e) = e.downcast_ref::<ModelError>() {
        return Some(model(e));
    }
    None
}

/// The one `main` of every binary: sets up logging, parses `A`, runs `run` and prints any
/// error once, prefixed by the binary's name, as `NAME: error: CAUSE: CAUSE…`.
///
/// `run` returns the exit code of a finished run (a run can finish and still report failure,
/// e.g. [`EXIT_NO_GRASP`]); an error exits with [`exit_code_of`] it. Usage errors exit with 2
/// from clap. See [`EXIT_CODES_HELP`].
pub fn main_with<A, F>(name: &str, run: F) -> std::process::ExitCode
where
    A: clap::Parser + std::fmt::Debug,
    F: FnOnce(A) -> anyhow::Result<std::process::ExitCode>,
{
    init_logging();
    let args = A::parse();
    tracing::debug!(?args, "parsed");
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::from(exit_code_of(&e))
        }
    }
}

/// A flag value out of its range: what was given and what to give instead (clap prints it
/// after the flag's name).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct FlagValueError(String);

impl From<String> for FlagValueError {
    fn from(message: String) -> Self {
        Self(message)
    }
}

/// A `value_parser` for a finite number greater than zero.
pub fn positive_real(s: &str) -> Result<Real, FlagValueError> {
    match s.trim().parse::<Real>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not allowed; give a finite number greater than 0").into()),
        Err(e) => Err(format!("{e}; give a finite number greater than 0").into()),
    }
}

/// A `value_parser` for a finite number at least zero.
pub fn non_negative_real(s: &str) -> Result<Real, FlagValueError> {
    match s.trim().parse::<Real>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(v) => Err(format!("{v} is not allowed; give a finite number ≥ 0").into()),
        Err(e) => Err(format!("{e}; give a finite number ≥ 0").into()),
    }
}

/// A `value_parser` for a fraction in [0, 1).
pub fn fraction(s: &str) -> Result<Real, FlagValueError> {
    match s.trim().parse::<Real>() {
        Ok(v) if (0.0..1.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("{v} is not allowed; give a number with 0 ≤ x < 1").into()),
        Err(e) => Err(format!("{e}; give a number with 0 ≤ x < 1").into()),
    }
}

/// A `value_parser` for a whole number at least 1.
pub fn positive_int<T>(s: &str) -> Result<T, FlagValueError>
where
    T: std::str::FromStr + PartialOrd + From<u8>,
    T::Err: std::fmt::Display,
{
    match s.trim().parse::<T>() {
        Ok(v) if v >= T::from(1) => Ok(v),
        Ok(_) => Err("0 is not allowed; give a whole number ≥ 1"
            .to_string()
            .into()),
        Err(e) => Err(format!("{e}; give a whole number ≥ 1").into()),
    }
}

/// A short description of a loaded object: source, size, mass, centre of mass.
pub fn describe_object(object: &Object) -> String {
    let (lo, hi) = object.mesh.aabb().unwrap_or_default();
    let size = hi - lo;
    format!(
        "object {}: {} ({} vertices, {} triangles), {:.1} × {:.1} × {:.1} cm, {:.3} kg, \
         centre of mass ({:.4}, {:.4}, {:.4}) m in the body frame",
        object.name,
        object.mesh.source,
        object.mesh.vertices.len(),
        object.mesh.faces.len(),
        100.0 * size.x,
        100.0 * size.y,
        100.0 * size.z,
        object.mass,
        object.com.x,
        object.com.y,
        object.com.z
    )
}

/// A short description of a loaded hand: name, URDF, degrees of freedom, planner fingers.
pub fn describe_hand(hand: &HandModel) -> String {
    let fingers: Vec<String> = hand
        .planner_tips()
        .map(|t| {
            format!(
                "{} ({}, r = {} m)",
                t.finger, hand.links[t.link].name, t.radius
            )
        })
        .collect();
    format!(
        "hand {}: {}, q ∈ R^{} (wrist 6 + {} joints), planner fingers {}",
        hand.name,
        hand.urdf_source,
        hand.dof(),
        hand.joints.len(),
        fingers.join(", ")
    )
}

/// The rest poses as a table: index, probability, COM height, facet normal, world pose.
pub fn rest_pose_table(poses: &[crate::geometry::rest_pose::RestPose]) -> String {
    let mut s = format!("{} stable rest poses (table top at z = 0):\n", poses.len());
    s.push_str(
        "  K  probability  com_height_m  facet_normal_body         pose: x y z  qw qx qy qz\n",
    );
    for (k, p) in poses.iter().enumerate() {
        let t = p.body_to_world.translation.vector;
        let q = p.body_to_world.rotation.quaternion();
        let n = p.facet_normal_body;
        s.push_str(&format!(
            "  {k}  {:>11.3}  {:>12.4}  ({:>6.3}, {:>6.3}, {:>6.3})  {:.4} {:.4} {:.4}  {:.4} {:.4} {:.4} {:.4}\n",
            p.probability, p.com_height, n.x, n.y, n.z, t.x, t.y, t.z, q.w, q.i, q.j, q.k
        ));
    }
    s
}

/// Why command-line arguments could not become a run's config.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArgsError {
    /// The object could not be loaded.
    #[error("loading the object")]
    Object(#[source] ObjectError),
    /// The hand could not be loaded.
    #[error("loading the hand")]
    Hand(#[source] HandError),
    /// A value could not be parsed.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// The arguments ask for nothing, or for something impossible.
    #[error("{0}")]
    Invalid(String),
}

/// Why a command-line value could not be parsed.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {message}")]
pub struct ParseError {
    /// The option or file line, e.g. `--contacts` or `contacts.txt:3`.
    pub what: String,
    /// What is wrong and the expected form.
    pub message: String,
}

/// Parses a placement `"x,y,z;x,y,z;x,y,z"` (metres, thumb; index; middle).
pub fn parse_placement(text: &str, what: &str) -> Result<Vec<crate::math::Point3>, ParseError> {
    let err = |message: String| ParseError {
        what: what.to_string(),
        message,
    };
    let points: Vec<&str> = text.split(';').map(str::trim).collect();
    if points.len() != 3 {
        return Err(err(format!(
            "{} points in `{text}`; give thumb, index and middle as \"x,y,z;x,y,z;x,y,z\" in metres",
            points.len()
        )));
    }
    points
        .iter()
        .map(|p| {
            let c: Vec<Real> = p
                .split(',')
                .map(|v| v.trim().parse::<Real>())
                .collect::<Result<_, _>>()
                .map_err(|e| err(format!("`{p}`: {e}; expected x,y,z in metres")))?;
            match c[..] {
                [x, y, z] if c.iter().all(|v| v.is_finite()) => {
                    Ok(crate::math::Point3::new(x, y, z))
                }
                _ => Err(err(format!(
                    "`{p}`: expected three finite numbers x,y,z in metres"
                ))),
            }
        })
        .collect()
}

/// Reads placements from a file, one `"x,y,z;x,y,z;x,y,z"` per line; blank lines and lines
/// starting with `#` are skipped.
pub fn read_placements(
    path: &std::path::Path,
) -> Result<Vec<Vec<crate::math::Point3>>, ParseError> {
    let text = std::fs::read_to_string(path).map_err(|e| ParseError {
        what: path.display().to_string(),
        message: format!("cannot read: {e}"),
    })?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        out.push(parse_placement(
            line,
            &format!("{}:{}", path.display(), i + 1),
        )?);
    }
    if out.is_empty() {
        return Err(ParseError {
            what: path.display().to_string(),
            message: "no placements in the file".into(),
        });
    }
    Ok(out)
}

/// Parses an object pose `"x y z qw qx qy qz"` (metres; the quaternion is normalised).
pub fn parse_pose(text: &str) -> Result<crate::math::Iso3, ParseError> {
    let err = |message: String| ParseError {
        what: "--object-pose".into(),
        message,
    };
    let v: Vec<Real> = text
        .split_whitespace()
        .map(str::parse::<Real>)
        .collect::<Result<_, _>>()
        .map_err(|e| err(format!("`{text}`: {e}; expected \"x y z qw qx qy qz\"")))?;
    if v.len() != 7 || !v.iter().all(|x| x.is_finite()) {
        return Err(err(format!(
            "`{text}`: expected 7 finite numbers \"x y z qw qx qy qz\""
        )));
    }
    let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
    if q.norm() < 1e-9 {
        return Err(err("the quaternion is zero".into()));
    }
    Ok(crate::math::Iso3::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        crate::math::UnitQuat::from_quaternion(q),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::json::GraspsFileError;
    use crate::pipeline::infer::InferError;

    fn write_error() -> GraspsFileError {
        GraspsFileError::Io {
            path: "/nonexistent/grasps.json".into(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        }
    }

    #[test]
    fn exit_codes_follow_the_cause_not_the_wrapper() {
        let bad_flag = ArgsError::Invalid("nothing to write".into());
        assert_eq!(exit_code_of(&anyhow::Error::from(bad_flag)), EXIT_BAD_INPUT);
        // A write failure deep inside a pipeline error, with context on top, is not input.
        let write = InferError::Pipeline(crate::Error::GraspsFile(write_error()));
        let e = anyhow::Error::from(write).context("running infer");
        assert_eq!(exit_code_of(&e), EXIT_OTHER);
        // The same I/O error marked as a read of a file the user named is input.
        assert_eq!(exit_code_of(&bad_input(write_error())), EXIT_BAD_INPUT);
        assert_eq!(exit_code_of(&anyhow::anyhow!("internal")), EXIT_OTHER);
        let no_pose = InferError::NoSuchRestPose {
            index: 9,
            object: "can".into(),
            count: 2,
        };
        assert_eq!(exit_code_of(&no_pose.into()), EXIT_BAD_INPUT);
    }
}
