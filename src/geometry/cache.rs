//! An on-disk store of what an object's set-up derives from its mesh alone: the solvers'
//! signed-distance grid ([`SdfGrid`]) and the clearance tests' Poisson-disk surface samples.
//!
//! Building them is most of a planning run's time on a scan (the lying cracker box: 1.1 s for
//! the grid's 1.3·10⁶ exact queries and 0.4 s for the samples' 1.6·10⁶ candidates, against
//! 0.2 s for 10 grasps), and they are the same every time the same mesh is planned on. So
//! `infer` keeps them in a folder ([`DerivedCache::default_dir`]) and reads them back.
//!
//! # Entries
//! One file per entry, `grid-K.bin` or `samples-K.bin`, with `K` the 128-bit key of everything
//! the values depend on: the store's format, what was built and by which version of the
//! build ([`crate::geometry::sdf_grid::BUILD_VERSION`], [`SAMPLES_VERSION`]), its parameters
//! and the build's constants (the grid's exact band and coarse step, the samples' candidate
//! density and cap),
//! and the mesh's vertices (bit patterns) and faces. Two passes of the standard library's
//! `DefaultHasher` (SipHash-1-3 with fixed keys) with different prefixes give the key's two
//! halves; a toolchain whose hasher differs names other files, and builds them again. A file is
//!
//! ```text
//!   "DXGCACHE" | format u32 | kind u32 | key [u8; 16] | payload length u64 | payload | hash(payload) u64
//! ```
//!
//! little-endian, written to a temporary file and renamed into place, so a killed run leaves
//! no half entry. A read checks the header, the key, the length and the checksum, and a grid
//! is then compared with the exact field at 64 nodes ([`SdfGrid::disagreement`]) and samples
//! with the surface at 64 points: an entry that fails any test is rebuilt and written again,
//! never used. The certificate's own exact queries do not read the store.
//!
//! # Size
//! After each write the oldest entries (by modification time, which a read refreshes) are
//! removed until the folder holds at most [`DerivedCache::limit`] bytes of entries, and so
//! are temporary files of writes killed over an hour before. Other files are left alone.

use super::field::SignedDistanceField;
use super::mesh::Mesh;
use super::sample::{CANDIDATE_DENSITY, MAX_POISSON_CANDIDATES};
use super::sdf_grid::{SdfGrid, BUILD_VERSION, COARSE, EXACT_BAND};
use crate::atomic_file::write_atomic;
use crate::math::{Point3, Real};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::SystemTime;

/// The file layout's version; a change makes every older entry a miss.
const FORMAT: u32 = 1;
/// Magic bytes at the start of every entry.
const MAGIC: &[u8; 8] = b"DXGCACHE";
/// Bumped whenever [`crate::geometry::sample::sample_poisson_disk`] would give other points
/// for the same mesh, spacing and seed.
pub const SAMPLES_VERSION: u32 = 1;
/// Nodes (and samples) of an entry checked against the mesh when it is read.
const SPOT_CHECKS: usize = 64;
/// The environment variable naming the store's folder; `off` (or empty) turns it off.
pub const CACHE_ENV: &str = "DEXGRASP_CACHE";
/// The largest file read as an entry, bytes: a grid of `sdf_grid::MAX_NODES` `f32` values or
/// `MAX_POISSON_CANDIDATES` points, and the frame.
const MAX_ENTRY_BYTES: u64 = {
    let grid = 4 * crate::geometry::sdf_grid::MAX_NODES as u64;
    let samples = 24 * MAX_POISSON_CANDIDATES as u64;
    (if grid > samples { grid } else { samples }) + 64
};
/// Age beyond which a write's temporary file is taken for one whose process was killed.
const STALE_TEMP: std::time::Duration = std::time::Duration::from_secs(3600);
/// Default size limit of the store's entries, bytes.
pub const DEFAULT_LIMIT: u64 = 1 << 30;

/// What an entry holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Grid = 1,
    Samples = 2,
}

impl Kind {
    fn prefix(self) -> &'static str {
        match self {
            Kind::Grid => "grid",
            Kind::Samples => "samples",
        }
    }
}

/// How often the store answered, in this process.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Entries read back and used.
    pub hits: usize,
    /// Entries built because none was stored (or the stored one failed its checks).
    pub misses: usize,
    /// Entries that could not be written (the error is logged).
    pub write_failures: usize,
}

/// The store in one folder (module docs).
#[derive(Debug)]
pub struct DerivedCache {
    dir: PathBuf,
    limit: u64,
    hits: AtomicUsize,
    misses: AtomicUsize,
    write_failures: AtomicUsize,
}

impl DerivedCache {
    /// The store in `dir` (created on the first write), holding at most [`DEFAULT_LIMIT`].
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            limit: DEFAULT_LIMIT,
            hits: AtomicUsize::new(0),
            misses: AtomicUsize::new(0),
            write_failures: AtomicUsize::new(0),
        }
    }

    /// The same store with a size limit of `bytes`.
    pub fn with_limit(mut self, bytes: u64) -> Self {
        self.limit = bytes;
        self
    }

    /// The folder named by `DEXGRASP_CACHE`, else `dexgrasp` in the platform's cache folder
    /// (`$XDG_CACHE_HOME` or `~/.cache` on Linux); `None` when the variable is `off` or
    /// empty, or no cache folder is known.
    pub fn default_dir() -> Option<PathBuf> {
        match std::env::var_os(CACHE_ENV) {
            Some(v) if v.is_empty() || v == "off" => None,
            Some(v) => Some(PathBuf::from(v)),
            None => dirs::cache_dir().map(|d| d.join("dexgrasp")),
        }
    }

    /// The store's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The size limit, bytes.
    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Hits, misses and failed writes so far.
    pub fn stats(&self) -> CacheStats {
        CacheStats {
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            write_failures: self.write_failures.load(Ordering::Relaxed),
        }
    }

    /// The grid `build` gives for `field`, the signed distance of `mesh`, over the mesh's box
    /// padded by `pad` at `spacing`: read back when stored and checked, else built and stored.
    pub fn grid(
        &self,
        mesh: &Mesh,
        field: &dyn SignedDistanceField,
        pad: Real,
        spacing: Real,
        build: impl FnOnce() -> Option<SdfGrid>,
    ) -> Option<SdfGrid> {
        let (lo, hi) = mesh.aabb()?;
        let key = grid_key(mesh, pad, spacing);
        if let Some(payload) = self.read(Kind::Grid, &key) {
            match decode_grid(&payload, lo, hi, pad, spacing) {
                Ok(grid) => match grid.disagreement(field, SPOT_CHECKS) {
                    None => {
                        self.hits.fetch_add(1, Ordering::Relaxed);
                        return Some(grid);
                    }
                    Some(why) => tracing::warn!(
                        "{}: disagrees with the mesh ({why}); rebuilding it",
                        self.path(Kind::Grid, &key).display()
                    ),
                },
                Err(why) => tracing::warn!(
                    "{}: {why}; rebuilding it",
                    self.path(Kind::Grid, &key).display()
                ),
            }
        }
        self.misses.fetch_add(1, Ordering::Relaxed);
        let grid = build()?;
        self.write(Kind::Grid, &key, &encode_grid(&grid));
        Some(grid)
    }

    /// The Poisson-disk samples `build` gives on `mesh` at `spacing` with `seed`: read back
    /// when stored and checked (every checked point on the surface, within `1e-9` m of it by
    /// `field`), else built and stored.
    pub fn surface_samples(
        &self,
        mesh: &Mesh,
        field: &dyn SignedDistanceField,
        spacing: Real,
        seed: u64,
        build: impl FnOnce() -> Vec<Point3>,
    ) -> Vec<Point3> {
        let key = samples_key(mesh, spacing, seed);
        if let Some(payload) = self.read(Kind::Samples, &key) {
            match decode_points(&payload) {
                Some(points) if on_surface(&points, field) => {
                    self.hits.fetch_add(1, Ordering::Relaxed);
                    return points;
                }
                _ => tracing::warn!(
                    "{}: not samples of this mesh; rebuilding them",
                    self.path(Kind::Samples, &key).display()
                ),
            }
        }
        self.misses.fetch_add(1, Ordering::Relaxed);
        let points = build();
        self.write(Kind::Samples, &key, &encode_points(&points));
        points
    }

    fn path(&self, kind: Kind, key: &[u8; 16]) -> PathBuf {
        let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
        self.dir.join(format!("{}-{hex}.bin", kind.prefix()))
    }

    /// The payload of the entry `key`, when its file exists and passes the header, length and
    /// checksum tests; refreshes its modification time (the size limit removes the oldest).
    fn read(&self, kind: Kind, key: &[u8; 16]) -> Option<Vec<u8>> {
        let path = self.path(kind, key);
        let len = std::fs::metadata(&path).ok()?.len();
        if len > MAX_ENTRY_BYTES {
            tracing::warn!(
                "{}: {len} bytes, more than any entry holds; rebuilding it",
                path.display()
            );
            return None;
        }
        let bytes = std::fs::read(&path).ok()?;
        match unframe(&bytes, kind, key) {
            Ok(payload) => {
                if let Ok(f) = std::fs::File::options().write(true).open(&path) {
                    let _ = f.set_modified(SystemTime::now());
                }
                Some(payload.to_vec())
            }
            Err(why) => {
                tracing::warn!("{}: {why}; rebuilding it", path.display());
                None
            }
        }
    }

    fn write(&self, kind: Kind, key: &[u8; 16], payload: &[u8]) {
        let path = self.path(kind, key);
        let written = std::fs::create_dir_all(&self.dir)
            .and_then(|()| write_atomic(&path, &frame(kind, key, payload)));
        match written {
            Ok(()) => self.trim(),
            Err(e) => {
                self.write_failures.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(
                    "could not store {} ({e}); the next run builds it again (--cache-dir DIR or --no-cache)",
                    path.display()
                );
            }
        }
    }

    /// Removes the oldest entries until those left hold at most `limit` bytes, and the
    /// temporary files of writes killed more than [`STALE_TEMP`] ago.
    fn trim(&self) {
        let Ok(dir) = std::fs::read_dir(&self.dir) else {
            return;
        };
        let now = SystemTime::now();
        let mut entries: Vec<(SystemTime, u64, PathBuf)> = Vec::new();
        for e in dir.filter_map(Result::ok) {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some((modified, len)) = e
                .metadata()
                .ok()
                .and_then(|m| Some((m.modified().ok()?, m.len())))
            else {
                continue;
            };
            if is_entry_name(&name) {
                entries.push((modified, len, e.path()));
            } else if is_temp_name(&name)
                && now
                    .duration_since(modified)
                    .is_ok_and(|age| age > STALE_TEMP)
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
        let mut total: u64 = entries.iter().map(|e| e.1).sum();
        entries.sort();
        for (_, len, path) in entries {
            if total <= self.limit {
                break;
            }
            if std::fs::remove_file(&path).is_ok() {
                total -= len;
            }
        }
    }
}

/// Whether `name` is the temporary file of an entry's write (`.NAME.PID.N.tmp`,
/// [`crate::atomic_file::temp_path_beside`]).
fn is_temp_name(name: &str) -> bool {
    name.strip_prefix('.')
        .and_then(|n| n.strip_suffix(".tmp"))
        .and_then(|n| n.split_once(".bin."))
        .is_some_and(|(entry, _)| is_entry_name(&format!("{entry}.bin")))
}

/// Whether `name` is an entry's file name (`grid-` or `samples-`, 32 hex digits, `.bin`).
fn is_entry_name(name: &str) -> bool {
    let hex = [Kind::Grid, Kind::Samples]
        .iter()
        .find_map(|k| name.strip_prefix(k.prefix())?.strip_prefix('-'))
        .and_then(|rest| rest.strip_suffix(".bin"));
    hex.is_some_and(|h| h.len() == 32 && h.bytes().all(|b| b.is_ascii_hexdigit()))
}

/// The key of the grid of `mesh` padded by `pad` at `spacing`, with the build's constants.
fn grid_key(mesh: &Mesh, pad: Real, spacing: Real) -> [u8; 16] {
    let params = [pad, spacing, EXACT_BAND, COARSE as Real];
    key(Kind::Grid, BUILD_VERSION, mesh, &params)
}

/// The key of the Poisson-disk samples of `mesh` at `spacing` with `seed`, with the
/// sampler's constants.
fn samples_key(mesh: &Mesh, spacing: Real, seed: u64) -> [u8; 16] {
    let params = [
        spacing,
        seed as Real,
        CANDIDATE_DENSITY,
        MAX_POISSON_CANDIDATES as Real,
    ];
    key(Kind::Samples, SAMPLES_VERSION, mesh, &params)
}

/// The 128-bit key of an entry (module docs).
fn key(kind: Kind, version: u32, mesh: &Mesh, params: &[Real]) -> [u8; 16] {
    let half = |salt: u8| {
        let mut h = DefaultHasher::new();
        salt.hash(&mut h);
        FORMAT.hash(&mut h);
        (kind as u32).hash(&mut h);
        version.hash(&mut h);
        for p in params {
            p.to_bits().hash(&mut h);
        }
        mesh.vertices.len().hash(&mut h);
        for v in &mesh.vertices {
            for c in v.coords.iter() {
                c.to_bits().hash(&mut h);
            }
        }
        mesh.faces.hash(&mut h);
        h.finish()
    };
    let mut key = [0u8; 16];
    key[..8].copy_from_slice(&half(0).to_le_bytes());
    key[8..].copy_from_slice(&half(1).to_le_bytes());
    key
}

/// The standard library's default hash of `bytes` (SipHash-1-3, fixed keys): the payload's
/// checksum.
fn checksum(bytes: &[u8]) -> u64 {
    let mut h = DefaultHasher::new();
    h.write(bytes);
    h.finish()
}

/// The whole file of an entry.
fn frame(kind: Kind, key: &[u8; 16], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len() + 48);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT.to_le_bytes());
    out.extend_from_slice(&(kind as u32).to_le_bytes());
    out.extend_from_slice(key);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(payload);
    out.extend_from_slice(&checksum(payload).to_le_bytes());
    out
}

/// The payload of an entry's file, or what is wrong with it.
fn unframe<'b>(bytes: &'b [u8], kind: Kind, key: &[u8; 16]) -> Result<&'b [u8], String> {
    const HEAD: usize = 8 + 4 + 4 + 16 + 8;
    if bytes.len() < HEAD + 8 || &bytes[..8] != MAGIC {
        return Err("not a dexgrasp cache entry".into());
    }
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap_or_default());
    if u32_at(8) != FORMAT || u32_at(12) != kind as u32 {
        return Err("written in another format".into());
    }
    if &bytes[16..32] != key {
        return Err("its key is not its name's".into());
    }
    let len = u64::from_le_bytes(bytes[32..40].try_into().unwrap_or_default());
    if len != (bytes.len() - HEAD - 8) as u64 {
        return Err(format!(
            "{} payload bytes where the header says {len} (cut short?)",
            bytes.len() - HEAD - 8
        ));
    }
    let payload = &bytes[HEAD..bytes.len() - 8];
    let sum = u64::from_le_bytes(bytes[bytes.len() - 8..].try_into().unwrap_or_default());
    if sum != checksum(payload) {
        return Err("its checksum does not match (a damaged file)".into());
    }
    Ok(payload)
}

/// A grid's node values, `f32` little-endian.
fn encode_grid(grid: &SdfGrid) -> Vec<u8> {
    grid.values().iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// The grid of `payload` over the layout [`SdfGrid::build`] gives for these parameters.
fn decode_grid(
    payload: &[u8],
    lo: Point3,
    hi: Point3,
    pad: Real,
    spacing: Real,
) -> Result<SdfGrid, String> {
    if !payload.len().is_multiple_of(4) {
        return Err("a grid of partial node values".into());
    }
    let values = payload
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    SdfGrid::from_values(lo, hi, pad, spacing, values).map_err(|e| e.to_string())
}

/// Points as `f64` triples, little-endian.
fn encode_points(points: &[Point3]) -> Vec<u8> {
    points
        .iter()
        .flat_map(|p| p.coords.iter())
        .flat_map(|c| c.to_le_bytes())
        .collect()
}

/// The points of `payload`; `None` when it is not whole finite triples.
fn decode_points(payload: &[u8]) -> Option<Vec<Point3>> {
    if !payload.len().is_multiple_of(24) {
        return None;
    }
    payload
        .chunks_exact(24)
        .map(|c| {
            let x =
                |i: usize| Real::from_le_bytes(c[8 * i..8 * i + 8].try_into().unwrap_or_default());
            let p = Point3::new(x(0), x(1), x(2));
            p.coords.iter().all(|v| v.is_finite()).then_some(p)
        })
        .collect()
}

/// Whether [`SPOT_CHECKS`] points spread over `points` lie on the surface of `field`.
fn on_surface(points: &[Point3], field: &dyn SignedDistanceField) -> bool {
    let step = (points.len() / SPOT_CHECKS).max(1);
    points
        .iter()
        .step_by(step)
        .all(|p| field.distance(p).abs() <= 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::box_mesh;
    use crate::geometry::sdf::ObjectSdf;
    use crate::math::Vec3;

    const PAD: Real = 0.01;
    const SPACING: Real = 0.004;

    fn block() -> (Mesh, ObjectSdf) {
        let mesh = box_mesh("block", [0.02, 0.015, 0.01]);
        let sdf = ObjectSdf::new(&mesh);
        (mesh, sdf)
    }

    fn build(mesh: &Mesh, sdf: &ObjectSdf) -> SdfGrid {
        let (lo, hi) = mesh.aabb().unwrap();
        SdfGrid::build(sdf, lo, hi, PAD, SPACING).unwrap()
    }

    fn entries(dir: &Path) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
            .unwrap_or_default();
        v.sort();
        v
    }

    #[test]
    fn a_stored_grid_reads_back_to_the_bit_and_is_not_built_again() {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, sdf) = block();
        let cache = DerivedCache::new(dir.path());
        let first = cache
            .grid(&mesh, &sdf, PAD, SPACING, || Some(build(&mesh, &sdf)))
            .unwrap();
        let again = cache
            .grid(&mesh, &sdf, PAD, SPACING, || {
                panic!("built although stored")
            })
            .unwrap();
        let bits = |g: &SdfGrid| g.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&first), bits(&again));
        assert_eq!(first.bounds(), again.bounds());
        let p = Point3::new(0.013, -0.004, 0.007);
        assert_eq!(
            first.lower_bound(&p).to_bits(),
            again.lower_bound(&p).to_bits()
        );
        assert_eq!(
            cache.stats(),
            CacheStats {
                hits: 1,
                misses: 1,
                write_failures: 0
            }
        );
        assert_eq!(entries(dir.path()).len(), 1);
    }

    #[test]
    fn another_mesh_or_spacing_is_another_entry() {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, sdf) = block();
        let cache = DerivedCache::new(dir.path());
        cache.grid(&mesh, &sdf, PAD, SPACING, || Some(build(&mesh, &sdf)));
        let mut moved = mesh.clone();
        moved.vertices[0].x += 1e-12;
        let moved_sdf = ObjectSdf::new(&moved);
        let mut built = false;
        cache.grid(&moved, &moved_sdf, PAD, SPACING, || {
            built = true;
            Some(build(&moved, &moved_sdf))
        });
        assert!(
            built,
            "a vertex moved by 1e-12 m must not read the old grid"
        );
        let mut built = false;
        let (lo, hi) = mesh.aabb().unwrap();
        cache.grid(&mesh, &sdf, PAD, 0.005, || {
            built = true;
            SdfGrid::build(&sdf, lo, hi, PAD, 0.005).ok()
        });
        assert!(built);
        assert_eq!(entries(dir.path()).len(), 3);
    }

    #[test]
    fn a_damaged_or_wrong_entry_is_rebuilt_and_never_used() {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, sdf) = block();
        let cache = DerivedCache::new(dir.path());
        let good = build(&mesh, &sdf);
        cache.grid(&mesh, &sdf, PAD, SPACING, || Some(good.clone()));
        let path = entries(dir.path()).pop().unwrap();
        let original = std::fs::read(&path).unwrap();
        let rebuilds = |bytes: &[u8]| {
            std::fs::write(&path, bytes).unwrap();
            let mut built = false;
            let g = cache
                .grid(&mesh, &sdf, PAD, SPACING, || {
                    built = true;
                    Some(good.clone())
                })
                .unwrap();
            assert_eq!(g.values(), good.values());
            built
        };
        // One flipped bit in the values: the checksum.
        let mut flipped = original.clone();
        flipped[100] ^= 1;
        assert!(rebuilds(&flipped));
        // Cut short: the length.
        assert!(rebuilds(&original[..original.len() - 13]));
        // Not an entry at all.
        assert!(rebuilds(b"hello"));
        // Larger than any entry: not read at all.
        let huge = std::fs::File::create(&path).unwrap();
        huge.set_len(MAX_ENTRY_BYTES + 1).unwrap();
        drop(huge);
        let mut built = false;
        cache.grid(&mesh, &sdf, PAD, SPACING, || {
            built = true;
            Some(good.clone())
        });
        assert!(built && std::fs::metadata(&path).unwrap().len() < MAX_ENTRY_BYTES);
        // A well-formed entry whose values are not the field's: the spot checks.
        let wrong: Vec<f32> = good.values().iter().map(|v| v + 1e-3).collect();
        let (lo, hi) = mesh.aabb().unwrap();
        let shifted = SdfGrid::from_values(lo, hi, PAD, SPACING, wrong).unwrap();
        let key = grid_key(&mesh, PAD, SPACING);
        assert_eq!(cache.path(Kind::Grid, &key), path);
        let framed = frame(Kind::Grid, &key, &encode_grid(&shifted));
        assert!(rebuilds(&framed));
        // Each rebuild wrote the good entry back.
        assert_eq!(std::fs::read(&path).unwrap(), original);
        assert!(!rebuilds(&original));
    }

    #[test]
    fn samples_read_back_when_they_lie_on_the_mesh() {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, sdf) = block();
        let cache = DerivedCache::new(dir.path());
        let points: Vec<Point3> =
            crate::geometry::sample::sample_poisson_disk(&mesh, 0.003, None, 0)
                .unwrap()
                .iter()
                .map(|s| s.point)
                .collect();
        let first = cache.surface_samples(&mesh, &sdf, 0.003, 0, || points.clone());
        let again =
            cache.surface_samples(&mesh, &sdf, 0.003, 0, || panic!("built although stored"));
        assert_eq!(first, points);
        assert_eq!(again, points);
        // Another seed is another entry.
        let mut built = false;
        cache.surface_samples(&mesh, &sdf, 0.003, 1, || {
            built = true;
            Vec::new()
        });
        assert!(built);
        // Points off the surface under a valid frame are not used.
        let key = samples_key(&mesh, 0.003, 0);
        let off: Vec<Point3> = points.iter().map(|p| p + Vec3::repeat(1e-4)).collect();
        std::fs::write(
            cache.path(Kind::Samples, &key),
            frame(Kind::Samples, &key, &encode_points(&off)),
        )
        .unwrap();
        let mut built = false;
        let read = cache.surface_samples(&mesh, &sdf, 0.003, 0, || {
            built = true;
            points.clone()
        });
        assert!(built);
        assert_eq!(read, points);
    }

    #[test]
    fn the_oldest_entries_go_beyond_the_limit_and_other_files_stay() {
        let dir = tempfile::tempdir().unwrap();
        let (mesh, sdf) = block();
        let other = dir.path().join("notes.txt");
        std::fs::write(&other, vec![b'x'; 100_000]).unwrap();
        let size = frame(Kind::Grid, &[0; 16], &encode_grid(&build(&mesh, &sdf))).len() as u64;
        // Room for two grids.
        let cache = DerivedCache::new(dir.path()).with_limit(2 * size + size / 2);
        let mut paths = Vec::new();
        for k in 0..3 {
            let mut m = mesh.clone();
            m.vertices[0].x += k as Real * 1e-9;
            let s = ObjectSdf::new(&m);
            cache.grid(&m, &s, PAD, SPACING, || Some(build(&m, &s)));
            let key = grid_key(&m, PAD, SPACING);
            let path = cache.path(Kind::Grid, &key);
            // Modification times one second apart, oldest first.
            let t = SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1_000_000 + k);
            std::fs::File::options()
                .write(true)
                .open(&path)
                .unwrap()
                .set_modified(t)
                .unwrap();
            paths.push(path);
        }
        // The third write trimmed after its own file got a fresh time; trim again with the
        // times set above.
        cache.trim();
        assert!(
            !paths[0].exists(),
            "the oldest entry stays beyond the limit"
        );
        assert!(paths[1].exists() && paths[2].exists());
        assert!(other.exists(), "a file that is not an entry was removed");
        // A killed write's temporary file goes once it is an hour old, not before.
        let name = paths[2].file_name().unwrap().to_string_lossy().into_owned();
        let (old_tmp, new_tmp) = (
            dir.path().join(format!(".{name}.1.0.tmp")),
            dir.path().join(format!(".{name}.1.1.tmp")),
        );
        std::fs::write(&old_tmp, b"partial").unwrap();
        std::fs::write(&new_tmp, b"partial").unwrap();
        let two_hours_ago = SystemTime::now() - std::time::Duration::from_secs(7200);
        std::fs::File::options()
            .write(true)
            .open(&old_tmp)
            .unwrap()
            .set_modified(two_hours_ago)
            .unwrap();
        cache.trim();
        assert!(!old_tmp.exists() && new_tmp.exists());
    }

    #[test]
    fn an_unwritable_folder_costs_a_rebuild_not_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("a file");
        std::fs::write(&file, b"").unwrap();
        let (mesh, sdf) = block();
        let cache = DerivedCache::new(file.join("below"));
        let g = cache.grid(&mesh, &sdf, PAD, SPACING, || Some(build(&mesh, &sdf)));
        assert!(g.is_some());
        assert_eq!(cache.stats().write_failures, 1);
    }

    #[test]
    fn entry_names_are_recognised_exactly() {
        assert!(is_entry_name("grid-0123456789abcdef0123456789abcdef.bin"));
        assert!(is_entry_name(
            "samples-0123456789abcdef0123456789abcdef.bin"
        ));
        assert!(!is_entry_name("grid-0123456789abcdef0123456789abcde.bin"));
        assert!(!is_entry_name("grid-0123456789abcdef0123456789abcdeg.bin"));
        assert!(!is_entry_name("mesh-0123456789abcdef0123456789abcdef.bin"));
        assert!(!is_entry_name(
            "grid-0123456789abcdef0123456789abcdef.bin.tmp"
        ));
        assert!(is_temp_name(
            ".grid-0123456789abcdef0123456789abcdef.bin.4242.0.tmp"
        ));
        assert!(!is_temp_name(".notes.txt.4242.0.tmp"));
        assert!(!is_temp_name("grid-0123456789abcdef0123456789abcdef.bin"));
    }
}
