//! Loading meshes from OBJ / STL / PLY files, validating them, and writing OBJ.
//!
//! Every loader reads positions and triangles only: normals, texture coordinates, colours and
//! materials are ignored, so a textured scan whose `.mtl` or images are missing still loads.
//! OBJ coordinates are parsed at full `f64` precision.
//! [`load_mesh`] always ends with [`validate`], so a mesh that reaches the planner is non-empty,
//! finite, correctly indexed and plausibly in metres.

use super::mesh::{Mesh, MeshDefect};
use super::topology::{analyze, TopologyReport};
use crate::math::{Point3, Real};
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Largest bounding-box extent accepted as metres; a larger object is almost surely in mm or cm.
pub const MAX_EXTENT: Real = 2.0;
/// Smallest bounding-box extent accepted as metres; a hand cannot grasp anything smaller.
pub const MIN_EXTENT: Real = 0.005;
/// Extent a suggested `--scale` aims for: a typical graspable object.
const TYPICAL_EXTENT: Real = 0.2;

/// Most triangles [`load_mesh`] accepts: beyond it the signed-distance structures outgrow a
/// planner's memory and time; decimate the mesh first.
pub const MAX_MESH_TRIANGLES: usize = 5_000_000;

/// The [`MeshError::TooManyTriangles`] check of [`load_mesh`], with the limit as a parameter.
pub fn check_triangle_count(path: &Path, triangles: usize, limit: usize) -> Result<(), MeshError> {
    if triangles > limit {
        return Err(MeshError::TooManyTriangles {
            path: path.to_owned(),
            triangles,
            limit,
        });
    }
    Ok(())
}

/// Why a mesh could not be loaded or was rejected. Every message names the file or mesh, what
/// was wrong, and how to fix it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MeshError {
    /// The file could not be opened, read or written.
    #[error("{path}: cannot access mesh file: {error}; check the path and its permissions")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error; not a `source`, as the message already shows it and a chain would
        /// print it twice.
        error: std::io::Error,
    },
    /// The file is not valid in the format its extension names.
    #[error("{path}: not a valid {format} file: {message}; re-export it as a triangle mesh")]
    Parse {
        /// The file.
        path: PathBuf,
        /// `OBJ`, `STL` or `PLY`.
        format: &'static str,
        /// What the parser reported.
        message: String,
    },
    /// More triangles than [`MAX_MESH_TRIANGLES`].
    #[error("{path}: {triangles} triangles, over the limit of {limit}; decimate the mesh (e.g. quadric decimation in MeshLab or Blender) to at most {limit} triangles")]
    TooManyTriangles {
        /// The file.
        path: PathBuf,
        /// Triangles in the file.
        triangles: usize,
        /// The limit.
        limit: usize,
    },
    /// The extension is none of `obj`, `stl`, `ply`.
    #[error("{path}: unsupported mesh format `{ext}`; convert it to .obj, .stl or .ply")]
    UnsupportedFormat {
        /// The file.
        path: PathBuf,
        /// The extension found (empty when there is none).
        ext: String,
    },
    /// The scale factor is zero, negative or not finite (a negative one would turn the mesh
    /// inside out).
    #[error("{path}: invalid scale {scale}; pass a positive factor such as --scale 0.001 for mm")]
    InvalidScale {
        /// The file.
        path: PathBuf,
        /// The factor given.
        scale: Real,
    },
    /// The mesh is empty, has a non-finite vertex, or a face index out of range.
    #[error(transparent)]
    Structure(#[from] MeshDefect),
    /// All vertices coincide, so the mesh has no size.
    #[error("{mesh}: all vertices coincide (zero extent); the file holds no usable surface")]
    Degenerate {
        /// The mesh source.
        mesh: String,
    },
    /// The largest bounding-box extent is implausible in metres.
    #[error("{mesh}: largest bounding-box extent is {extent:.4} m, outside {MIN_EXTENT}–{MAX_EXTENT} m; the file is probably not in metres: load it with --scale {suggestion}")]
    Units {
        /// The mesh source.
        mesh: String,
        /// Largest bounding-box side in file units times the scale given.
        extent: Real,
        /// A power of ten that brings the extent near 0.2 m.
        suggestion: Real,
    },
}

/// Loads a triangle mesh from `.obj`, `.stl` or `.ply` (case-insensitive extension), multiplies
/// every vertex by `scale` (e.g. 0.001 for a file in millimetres), and validates it.
///
/// Polygons are triangulated by fan. The mesh's `source` is the path.
///
/// # Example
///
/// A tetrahedron written in millimetres, loaded in metres:
///
/// ```
/// use dexgrasp::geometry::mesh_io::load_mesh;
///
/// let dir = std::env::temp_dir().join(format!("dexgrasp-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("tetra.obj");
/// let obj = "v 0 0 0\nv 100 0 0\nv 0 100 0\nv 0 0 100\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
/// std::fs::write(&path, obj).unwrap();
///
/// let mesh = load_mesh(&path, 0.001).unwrap();
/// assert_eq!((mesh.vertices.len(), mesh.faces.len()), (4, 4));
/// let (lo, hi) = mesh.aabb().unwrap();
/// assert!(((hi - lo).max() - 0.1).abs() < 1e-12);
/// assert!((mesh.volume() - 0.1f64.powi(3) / 6.0).abs() < 1e-12);
/// std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub fn load_mesh(path: &Path, scale: Real) -> Result<Mesh, MeshError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(MeshError::InvalidScale {
            path: path.to_owned(),
            scale,
        });
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let loader: fn(&Path, File) -> Result<Mesh, MeshError> = match ext.as_str() {
        "obj" => load_obj,
        "stl" => load_stl,
        "ply" => load_ply,
        _ => {
            return Err(MeshError::UnsupportedFormat {
                path: path.to_owned(),
                ext,
            })
        }
    };
    let io = |error| MeshError::Io {
        path: path.to_owned(),
        error,
    };
    let file = File::open(path).map_err(io)?;
    if file.metadata().map_err(io)?.len() == 0 {
        return Err(MeshDefect::Empty {
            mesh: path.display().to_string(),
            vertices: 0,
            faces: 0,
        }
        .into());
    }
    let mut mesh = loader(path, file)?;
    check_triangle_count(path, mesh.faces.len(), MAX_MESH_TRIANGLES)?;
    for p in &mut mesh.vertices {
        p.coords *= scale;
    }
    validate(&mesh)?;
    Ok(mesh)
}

/// Checks what the planner relies on and returns the mesh's topology.
///
/// Errors: a structural defect ([`Mesh::check_structure`]: no vertices or triangles, a
/// non-finite coordinate, a vertex index out of range), zero extent, or a largest bounding-box side outside [`MIN_EXTENT`]–[`MAX_EXTENT`] m (wrong
/// units). Holes, non-manifold edges, flipped neighbours and degenerate triangles are only
/// logged as a warning: real scans have them and signed distance copes.
pub fn validate(mesh: &Mesh) -> Result<TopologyReport, MeshError> {
    mesh.check_structure()?;
    let name = || mesh.source.clone();
    let extent = largest_extent(mesh);
    if extent <= 0.0 {
        return Err(MeshError::Degenerate { mesh: name() });
    }
    if !(MIN_EXTENT..=MAX_EXTENT).contains(&extent) {
        return Err(MeshError::Units {
            mesh: name(),
            extent,
            suggestion: scale_suggestion(extent),
        });
    }
    let report = analyze(mesh);
    if !report.is_watertight_manifold() || report.degenerate_faces > 0 {
        tracing::warn!(
            mesh = %mesh.source,
            boundary_edges = report.boundary_edges,
            non_manifold_edges = report.non_manifold_edges,
            inconsistent_edges = report.inconsistent_edges,
            degenerate_faces = report.degenerate_faces,
            "mesh is not a clean closed surface; signed distance may be unreliable near the defects"
        );
    }
    Ok(report)
}

/// Writes `mesh` as OBJ (positions and triangles, full `f64` precision), atomically: into a
/// temporary file in the same folder, then renamed over `path`, so a reader never sees half a file.
pub fn save_obj(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let io = |error| MeshError::Io {
        path: path.to_owned(),
        error,
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{file_name}.{}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut w = BufWriter::new(File::create(&tmp)?);
        writeln!(
            w,
            "# {} vertices, {} triangles, from {}",
            mesh.vertices.len(),
            mesh.faces.len(),
            mesh.source
        )?;
        for p in &mesh.vertices {
            writeln!(w, "v {} {} {}", p.x, p.y, p.z)?;
        }
        for f in &mesh.faces {
            writeln!(w, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    };
    write().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// Largest side of the axis-aligned bounding box (0 for a mesh without vertices).
fn largest_extent(mesh: &Mesh) -> Real {
    mesh.aabb().map(|(lo, hi)| (hi - lo).max()).unwrap_or(0.0)
}

/// The power of ten that maps `extent` closest (in log scale) to [`TYPICAL_EXTENT`].
pub(crate) fn scale_suggestion(extent: Real) -> Real {
    let k = (extent / TYPICAL_EXTENT).log10().round() as i32;
    // Integer powers of ten are exact, and 1/10^k rounds to the nearest double of 10^-k.
    if k >= 0 {
        1.0 / 10f64.powi(k)
    } else {
        10f64.powi(-k)
    }
}

fn parse_error(path: &Path, format: &'static str, message: impl ToString) -> MeshError {
    MeshError::Parse {
        path: path.to_owned(),
        format,
        message: message.to_string(),
    }
}

fn load_obj(path: &Path, file: File) -> Result<Mesh, MeshError> {
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are never read: a textured scan without its .mtl still loads.
    let (models, _) = tobj::load_obj_buf(&mut BufReader::new(file), &options, |_| {
        Err(tobj::LoadError::GenericFailure)
    })
    .map_err(|e| parse_error(path, "OBJ", e))?;
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for model in &models {
        let base = vertices.len() as u32;
        let m = &model.mesh;
        vertices.extend(
            m.positions
                .chunks_exact(3)
                .map(|c| Point3::new(c[0], c[1], c[2])),
        );
        faces.extend(
            m.indices
                .chunks_exact(3)
                .map(|c| [c[0] + base, c[1] + base, c[2] + base]),
        );
    }
    Ok(Mesh::new(path.display().to_string(), vertices, faces))
}

fn load_stl(path: &Path, file: File) -> Result<Mesh, MeshError> {
    let stl =
        stl_io::read_stl(&mut BufReader::new(file)).map_err(|e| parse_error(path, "STL", e))?;
    let vertices = stl
        .vertices
        .iter()
        .map(|v| Point3::new(v.0[0].into(), v.0[1].into(), v.0[2].into()))
        .collect();
    let mut faces = Vec::with_capacity(stl.faces.len());
    for t in &stl.faces {
        let idx = t.vertices.map(|i| u32::try_from(i).unwrap_or(u32::MAX));
        faces.push(idx);
    }
    Ok(Mesh::new(path.display().to_string(), vertices, faces))
}

/// Checks what ply-rs-bw would otherwise trip on, on a PLY file's bytes: every element's
/// declared row count against the bytes (binary) or lines (ASCII) after the header, so a
/// hostile count allocates nothing, and, in ASCII, that every value is a finite number, so a
/// `nan` is reported by element, row and value instead of as a grammar error at 1:1.
/// A header it cannot follow is left to the parser to report. `Err` is the message.
pub(crate) fn ply_precheck(bytes: &[u8]) -> Result<(), String> {
    let Some(end) = find(bytes, b"end_header") else {
        return Ok(());
    };
    let mut body_start = end + b"end_header".len();
    if bytes.get(body_start) == Some(&b'\r') {
        body_start += 1;
    }
    if bytes.get(body_start) == Some(&b'\n') {
        body_start += 1;
    }
    let header = String::from_utf8_lossy(&bytes[..end]);
    let body = &bytes[body_start..];
    let mut ascii = false;
    // (name, rows, least bytes per binary row)
    let mut elements: Vec<(String, u64, u64)> = Vec::new();
    for line in header.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            ["format", f, ..] => ascii = *f == "ascii",
            ["element", name, count] => {
                let Ok(count) = count.parse::<u64>() else {
                    return Ok(());
                };
                elements.push((name.to_string(), count, 0));
            }
            ["property", "list", count_type, ..] | ["property", count_type, _] => {
                let Some(e) = elements.last_mut() else {
                    return Ok(());
                };
                // An empty list is its count alone, so this is a lower bound.
                e.2 += ply_type_size(count_type).unwrap_or(1);
            }
            _ => {}
        }
    }
    if !ascii {
        let need = elements
            .iter()
            .fold(0u128, |a, e| a + u128::from(e.1) * u128::from(e.2));
        if need > body.len() as u128 {
            let (name, rows, _) = elements
                .iter()
                .max_by_key(|e| u128::from(e.1) * u128::from(e.2))
                .cloned()
                .unwrap_or_default();
            return Err(format!(
                "the header declares {rows} `{name}` rows, but the {} bytes after it cannot hold them; the file is truncated or the count is wrong",
                body.len()
            ));
        }
        return Ok(());
    }
    let text = String::from_utf8_lossy(body);
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let available = lines.clone().count() as u128;
    let total = elements.iter().fold(0u128, |a, e| a + u128::from(e.1));
    if total > available {
        let (name, rows, _) = elements
            .iter()
            .max_by_key(|e| e.1)
            .cloned()
            .unwrap_or_default();
        return Err(format!(
            "the header declares {rows} `{name}` rows ({total} in all), but the file has {available} data lines; the file is truncated or the count is wrong"
        ));
    }
    for (name, rows, _) in &elements {
        for row in 0..*rows {
            let Some(line) = lines.next() else {
                return Ok(());
            };
            for value in line.split_whitespace() {
                match value.parse::<f64>() {
                    Ok(v) if v.is_finite() => {}
                    Ok(_) => {
                        return Err(format!(
                            "element `{name}` row {row}: value `{value}` is not finite; remove that {name} or fix the exporter"
                        ))
                    }
                    Err(_) => {
                        return Err(format!(
                            "element `{name}` row {row}: `{value}` is not a number"
                        ))
                    }
                }
            }
        }
    }
    Ok(())
}

/// Bytes of a PLY scalar type, `None` for an unknown name.
fn ply_type_size(name: &str) -> Option<u64> {
    Some(match name {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "float" | "int32" | "uint32" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn load_ply(path: &Path, file: File) -> Result<Mesh, MeshError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    use std::io::Read;

    let mut bytes = Vec::new();
    BufReader::new(file)
        .read_to_end(&mut bytes)
        .map_err(|error| MeshError::Io {
            path: path.to_owned(),
            error,
        })?;
    ply_precheck(&bytes).map_err(|m| parse_error(path, "PLY", m))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(&bytes))
        .map_err(|e| parse_error(path, "PLY", e))?;
    let source = path.display().to_string();
    let scalar = |p: Option<&Property>| -> Option<Real> {
        match *p? {
            Property::Float(x) => Some(x.into()),
            Property::Double(x) => Some(x),
            Property::Char(x) => Some(x.into()),
            Property::UChar(x) => Some(x.into()),
            Property::Short(x) => Some(x.into()),
            Property::UShort(x) => Some(x.into()),
            Property::Int(x) => Some(x.into()),
            Property::UInt(x) => Some(x.into()),
            _ => None,
        }
    };
    let mut vertices = Vec::new();
    for (i, v) in ply
        .payload
        .get("vertex")
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .enumerate()
    {
        match (scalar(v.get("x")), scalar(v.get("y")), scalar(v.get("z"))) {
            (Some(x), Some(y), Some(z)) => vertices.push(Point3::new(x, y, z)),
            _ => {
                return Err(parse_error(
                    path,
                    "PLY",
                    format!("vertex {i} lacks a numeric x, y or z"),
                ))
            }
        }
    }
    let list = |p: Option<&Property>| -> Option<Vec<i64>> {
        Some(match p? {
            Property::ListChar(v) => v.iter().map(|&i| i.into()).collect(),
            Property::ListUChar(v) => v.iter().map(|&i| i.into()).collect(),
            Property::ListShort(v) => v.iter().map(|&i| i.into()).collect(),
            Property::ListUShort(v) => v.iter().map(|&i| i.into()).collect(),
            Property::ListInt(v) => v.iter().map(|&i| i.into()).collect(),
            Property::ListUInt(v) => v.iter().map(|&i| i.into()).collect(),
            _ => return None,
        })
    };
    let count = vertices.len();
    let mut faces = Vec::new();
    for (face, f) in ply
        .payload
        .get("face")
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .enumerate()
    {
        let Some(poly) = list(f.get("vertex_indices")).or_else(|| list(f.get("vertex_index")))
        else {
            return Err(parse_error(
                path,
                "PLY",
                format!("face {face} lacks an integer list `vertex_indices` or `vertex_index`"),
            ));
        };
        if poly.len() < 3 {
            return Err(parse_error(
                path,
                "PLY",
                format!("face {face} has only {} vertices", poly.len()),
            ));
        }
        let mut idx = Vec::with_capacity(poly.len());
        for &index in &poly {
            match u32::try_from(index) {
                Ok(i) if (i as usize) < count => idx.push(i),
                _ => {
                    return Err(MeshDefect::IndexOutOfRange {
                        mesh: source,
                        face,
                        index,
                        count,
                    }
                    .into());
                }
            }
        }
        faces.extend((1..idx.len() - 1).map(|k| [idx[0], idx[k], idx[k + 1]]));
    }
    Ok(Mesh::new(source, vertices, faces))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::primitives::box_mesh;

    #[test]
    fn scale_suggestion_is_the_fixing_power_of_ten() {
        assert_eq!(scale_suggestion(200.0), 0.001);
        assert_eq!(scale_suggestion(25.0), 0.01);
        assert_eq!(scale_suggestion(0.0002), 1000.0);
        assert_eq!(scale_suggestion(0.2), 1.0);
    }

    #[test]
    fn validate_accepts_a_box_and_reports_clean_topology() {
        let m = box_mesh("b", [0.05, 0.02, 0.01]);
        assert_eq!(validate(&m).unwrap(), TopologyReport::default());
    }

    #[test]
    fn validate_rejects_zero_extent_and_bad_units() {
        let mut m = box_mesh("b", [0.05, 0.02, 0.01]);
        m.vertices
            .iter_mut()
            .for_each(|p| *p = Point3::new(1.0, 1.0, 1.0));
        assert!(matches!(validate(&m), Err(MeshError::Degenerate { .. })));
        let tiny = box_mesh("t", [0.001, 0.001, 0.001]);
        match validate(&tiny) {
            Err(MeshError::Units {
                extent, suggestion, ..
            }) => {
                assert!((extent - 0.002).abs() < 1e-12);
                assert_eq!(suggestion, 100.0);
            }
            other => panic!("expected Units, got {other:?}"),
        }
    }
}
