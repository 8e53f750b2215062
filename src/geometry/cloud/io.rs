//! Reading a cloud file: PLY, PCD (the `pcd` module) or plain xyz, scaled, validated and
//! cleared of the table.

use super::{CloudError, PointCloud, MAX_CLOUD_FILE_BYTES, MAX_CLOUD_POINTS};
use crate::math::{Point3, Real, Vec3};
use std::path::Path;

/// Loads a cloud from `.ply`, `.pcd` or `.xyz` / `.txt` (case-insensitive), multiplies every
/// point by `scale`, validates it ([`super`] module docs) and drops the points below
/// [`super::TABLE_CLEARANCE`]. Normals are read when the file has them (`nx ny nz` in PLY,
/// `normal_x normal_y normal_z` in PCD, columns 4–6 in xyz).
pub fn load_cloud(path: &Path, scale: Real) -> Result<PointCloud, CloudError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(CloudError::InvalidScale {
            path: path.to_owned(),
            scale,
        });
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let parse: fn(&Path, &[u8]) -> Result<Raw, CloudError> = match ext.as_str() {
        "ply" => parse_ply,
        "pcd" => super::pcd::parse_pcd,
        "xyz" | "txt" => parse_xyz,
        _ => {
            return Err(CloudError::UnsupportedFormat {
                path: path.to_owned(),
                ext,
            })
        }
    };
    let io = |error| CloudError::Io {
        path: path.to_owned(),
        error,
    };
    let size = std::fs::metadata(path).map_err(io)?.len();
    let source_name = path.display().to_string();
    if size > MAX_CLOUD_FILE_BYTES {
        return Err(CloudError::TooLarge {
            source_name,
            what: "file size (bytes)",
            value: size,
            limit: MAX_CLOUD_FILE_BYTES,
        });
    }
    let bytes = std::fs::read(path).map_err(io)?;
    let raw = parse(path, &bytes)?;
    let mut cloud = raw.into_cloud(source_name, scale)?;
    cloud.validate()?;
    // `validate` refused an empty cloud, so an empty one here lost every point to the table.
    cloud.drop_table_points()?;
    Ok(cloud)
}

/// Parsed rows before validation: `[x, y, z]` and optional `[nx, ny, nz]`, file units.
pub(crate) struct Raw {
    pub(crate) points: Vec<[Real; 3]>,
    pub(crate) normals: Option<Vec<[Real; 3]>>,
}

impl Raw {
    /// Drops the all-NaN "no return" points (logged), scales, and builds the cloud.
    fn into_cloud(self, source: String, scale: Real) -> Result<PointCloud, CloudError> {
        if self.points.len() > MAX_CLOUD_POINTS {
            return Err(CloudError::TooLarge {
                source_name: source,
                what: "points",
                value: self.points.len() as u64,
                limit: MAX_CLOUD_POINTS as u64,
            });
        }
        let mut points = Vec::with_capacity(self.points.len());
        let mut normals = self.normals.as_ref().map(|_| Vec::new());
        let mut no_return = 0usize;
        for (i, p) in self.points.iter().enumerate() {
            if p.iter().all(|x| x.is_nan()) {
                no_return += 1;
                continue;
            }
            for (k, field) in ["x", "y", "z"].into_iter().enumerate() {
                if !p[k].is_finite() {
                    return Err(CloudError::NonFinite {
                        source_name: source,
                        point: i,
                        field,
                        value: p[k],
                    });
                }
            }
            points.push(Point3::new(p[0] * scale, p[1] * scale, p[2] * scale));
            if let (Some(out), Some(src)) = (&mut normals, &self.normals) {
                let n = src[i];
                for (k, field) in ["nx", "ny", "nz"].into_iter().enumerate() {
                    if !n[k].is_finite() {
                        return Err(CloudError::NonFinite {
                            source_name: source,
                            point: i,
                            field,
                            value: n[k],
                        });
                    }
                }
                out.push(Vec3::new(n[0], n[1], n[2]));
            }
        }
        if no_return > 0 {
            tracing::info!(cloud = %source, no_return, "dropped all-NaN (no-return) points");
        }
        Ok(PointCloud::new(source, points, normals))
    }
}

fn parse_error(path: &Path, format: &'static str, message: impl Into<String>) -> CloudError {
    CloudError::Parse {
        path: path.to_owned(),
        format,
        message: message.into(),
    }
}

/// Plain text: `x y z` or `x y z nx ny nz` per line, separated by spaces, tabs or commas;
/// blank lines and `#` / `//` comments skipped. Every data line has the same column count.
fn parse_xyz(path: &Path, bytes: &[u8]) -> Result<Raw, CloudError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        parse_error(
            path,
            "XYZ",
            format!("not UTF-8 text ({e}); save it as plain text"),
        )
    })?;
    let mut points = Vec::new();
    let mut normals: Vec<[Real; 3]> = Vec::new();
    let mut columns = None;
    for (no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        let want = *columns.get_or_insert(fields.len());
        if !(want == 3 || want == 6) {
            return Err(parse_error(
                path,
                "XYZ",
                format!(
                    "line {}: {} columns; each line must be `x y z` or `x y z nx ny nz`",
                    no + 1,
                    fields.len()
                ),
            ));
        }
        if fields.len() != want {
            return Err(parse_error(
                path,
                "XYZ",
                format!(
                    "line {}: {} columns where earlier lines have {want}; give every point the same fields",
                    no + 1,
                    fields.len()
                ),
            ));
        }
        let mut v = [0.0; 6];
        for (k, s) in fields.iter().enumerate() {
            v[k] = s.parse::<Real>().map_err(|_| {
                let field = ["x", "y", "z", "nx", "ny", "nz"][k];
                parse_error(
                    path,
                    "XYZ",
                    format!("line {}: field {field} `{s}` is not a number", no + 1),
                )
            })?;
        }
        points.push([v[0], v[1], v[2]]);
        if want == 6 {
            normals.push([v[3], v[4], v[5]]);
        }
    }
    let has_normals = columns == Some(6);
    Ok(Raw {
        points,
        normals: has_normals.then_some(normals),
    })
}

/// PLY (ASCII or binary): the `vertex` element's `x y z`, and `nx ny nz` when present;
/// faces are ignored.
fn parse_ply(path: &Path, bytes: &[u8]) -> Result<Raw, CloudError> {
    use ply_rs_bw::parser::Parser;
    use ply_rs_bw::ply::{DefaultElement, Property};
    crate::geometry::mesh_io::ply_precheck(bytes).map_err(|m| parse_error(path, "PLY", m))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| parse_error(path, "PLY", e.to_string()))?;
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
    let verts = ply
        .payload
        .get("vertex")
        .map(Vec::as_slice)
        .unwrap_or_default();
    let has_normals = verts
        .first()
        .is_some_and(|v| ["nx", "ny", "nz"].iter().all(|k| v.contains_key(*k)));
    let mut points = Vec::with_capacity(verts.len());
    let mut normals = Vec::new();
    for (i, v) in verts.iter().enumerate() {
        let get = |k: &str| {
            scalar(v.get(k)).ok_or_else(|| {
                parse_error(
                    path,
                    "PLY",
                    format!("vertex {i} lacks a numeric `{k}` property; export x, y, z as numbers"),
                )
            })
        };
        points.push([get("x")?, get("y")?, get("z")?]);
        if has_normals {
            normals.push([get("nx")?, get("ny")?, get("nz")?]);
        }
    }
    Ok(Raw {
        points,
        normals: has_normals.then_some(normals),
    })
}
