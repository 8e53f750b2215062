//! The PCL point-cloud format (`.pcd`, v0.7): `DATA ascii`, `binary` and `binary_compressed`.
//!
//! # Layout
//! A text header of `KEY values` lines, `#` comments allowed:
//! `VERSION`, `FIELDS` (names), `SIZE` (bytes per value), `TYPE` (`F` float, `I` signed,
//! `U` unsigned), `COUNT` (values per field, default 1), `WIDTH`, `HEIGHT`, `VIEWPOINT`,
//! `POINTS`, then `DATA`. After it:
//! * `ascii`: one point per line, the fields' values in order;
//! * `binary`: `POINTS` records of `Σ SIZE·COUNT` little-endian bytes;
//! * `binary_compressed`: a little-endian `u32` compressed size and `u32` raw size, then an
//!   LZF block whose raw bytes hold the fields one after another (all points' first field,
//!   then all points' second field, ...).
//!
//! Only `x y z` and `normal_x normal_y normal_z` are read; other fields (`rgb`, `curvature`,
//! ...) are skipped. `VIEWPOINT` (the sensor pose) is not applied: PCL stores points in the
//! cloud's own frame, which here must be the world frame.

use super::io::Raw;
use super::{CloudError, MAX_CLOUD_POINTS};
use crate::math::Real;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    F,
    I,
    U,
}

struct Field {
    name: String,
    size: usize,
    kind: Kind,
    count: usize,
}

fn err(path: &Path, message: impl Into<String>) -> CloudError {
    CloudError::Parse {
        path: path.to_owned(),
        format: "PCD",
        message: message.into(),
    }
}

/// Parses a PCD file's bytes (module docs).
pub(crate) fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<Raw, CloudError> {
    let mut pos = 0usize;
    let mut names: Vec<String> = Vec::new();
    let mut sizes: Vec<usize> = Vec::new();
    let mut kinds: Vec<Kind> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    let mut points: Option<usize> = None;
    let mut width_height: (Option<usize>, Option<usize>) = (None, None);
    let data;
    loop {
        if pos >= bytes.len() {
            return Err(err(
                path,
                "the header has no DATA line; is this a PCD file?",
            ));
        }
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end])
            .map_err(|_| err(path, "the header is not text; is this a PCD file?"))?
            .trim();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap_or_default().to_ascii_uppercase();
        let vals: Vec<&str> = it.collect();
        let ints = |what: &str| -> Result<Vec<usize>, CloudError> {
            vals.iter()
                .map(|v| {
                    v.parse::<usize>().map_err(|_| {
                        err(
                            path,
                            format!("header {what}: `{v}` is not a non-negative integer"),
                        )
                    })
                })
                .collect()
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = vals.iter().map(|s| s.to_string()).collect(),
            "SIZE" => sizes = ints("SIZE")?,
            "TYPE" => {
                kinds = vals
                    .iter()
                    .map(|v| match v.to_ascii_uppercase().as_str() {
                        "F" => Ok(Kind::F),
                        "I" => Ok(Kind::I),
                        "U" => Ok(Kind::U),
                        other => Err(err(
                            path,
                            format!("header TYPE: `{other}` is not F, I or U"),
                        )),
                    })
                    .collect::<Result<_, _>>()?
            }
            "COUNT" => counts = ints("COUNT")?,
            "WIDTH" => width_height.0 = ints("WIDTH")?.first().copied(),
            "HEIGHT" => width_height.1 = ints("HEIGHT")?.first().copied(),
            "POINTS" => points = ints("POINTS")?.first().copied(),
            "DATA" => {
                data = vals
                    .first()
                    .map(|s| s.to_ascii_lowercase())
                    .unwrap_or_default();
                break;
            }
            other => {
                return Err(err(
                    path,
                    format!("unknown header line `{other}`; is this a PCD v0.7 file?"),
                ))
            }
        }
    }
    if names.is_empty() {
        return Err(err(path, "the header has no FIELDS line"));
    }
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err(err(
            path,
            format!(
                "header: {} FIELDS but {} SIZE, {} TYPE and {} COUNT entries; give one per field",
                names.len(),
                sizes.len(),
                kinds.len(),
                counts.len()
            ),
        ));
    }
    let fields: Vec<Field> = (0..names.len())
        .map(|i| Field {
            name: names[i].clone(),
            size: sizes[i],
            kind: kinds[i],
            count: counts[i],
        })
        .collect();
    for f in &fields {
        let ok = match f.kind {
            Kind::F => f.size == 4 || f.size == 8,
            Kind::I | Kind::U => matches!(f.size, 1 | 2 | 4 | 8),
        };
        if !ok {
            return Err(err(
                path,
                format!(
                    "field `{}`: TYPE {:?} with SIZE {} is not a PCD type",
                    f.name, f.kind, f.size
                ),
            ));
        }
    }
    // WIDTH × HEIGHT is checked: a hostile header must not wrap it round to a small count.
    let organised = match width_height {
        (Some(w), Some(h)) => Some(w.checked_mul(h).ok_or_else(|| {
            err(
                path,
                format!("header WIDTH {w} × HEIGHT {h} overflows; give the real dimensions"),
            )
        })?),
        _ => None,
    };
    let n = match (points, organised) {
        (Some(p), Some(wh)) if p != wh => {
            return Err(err(
                path,
                format!(
                    "header POINTS {p} ≠ WIDTH × HEIGHT = {wh}; make POINTS the product of the two"
                ),
            ))
        }
        (Some(p), _) => p,
        (None, Some(wh)) => wh,
        _ => {
            return Err(err(
                path,
                "the header has neither POINTS nor WIDTH and HEIGHT",
            ))
        }
    };
    let find = |name: &str| fields.iter().position(|f| f.name == name);
    let (Some(ix), Some(iy), Some(iz)) = (find("x"), find("y"), find("z")) else {
        return Err(err(
            path,
            format!(
                "FIELDS `{}` lack x, y or z; export the point positions",
                names.join(" ")
            ),
        ));
    };
    let normal_idx = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let wanted: Vec<usize> = [ix, iy, iz]
        .into_iter()
        .chain(normal_idx.into_iter().flatten())
        .collect();
    for &f in &wanted {
        if fields[f].count == 0 {
            return Err(err(
                path,
                format!(
                    "header COUNT of field `{}` is 0; give it COUNT 1",
                    fields[f].name
                ),
            ));
        }
    }
    let record = fields
        .iter()
        .try_fold(0usize, |acc, f| {
            acc.checked_add(f.size.checked_mul(f.count)?)
        })
        .ok_or_else(|| {
            err(
                path,
                "header SIZE × COUNT overflows; give the real field sizes",
            )
        })?;
    let body = &bytes[pos..];
    // Sizes the header declares are checked against the bytes present before any allocation.
    let rows_possible = match data.as_str() {
        "ascii" => body.iter().filter(|&&b| b == b'\n').count() + 1,
        "binary" => body.len() / record.max(1),
        // LZF expands at most 88-fold (a 3-byte back-reference yields 264 bytes).
        _ => body.len().saturating_mul(88) / record.max(1),
    };
    if n > rows_possible {
        return Err(err(
            path,
            format!(
                "header POINTS {n}, but the {} bytes of {data} DATA hold at most {rows_possible} points; the file is truncated or POINTS is wrong",
                body.len()
            ),
        ));
    }
    if n > MAX_CLOUD_POINTS {
        return Err(CloudError::TooLarge {
            source_name: path.display().to_string(),
            what: "points",
            value: n as u64,
            limit: MAX_CLOUD_POINTS as u64,
        });
    }
    let values: Vec<Vec<Real>> = match data.as_str() {
        "ascii" => ascii_values(path, body, &fields, n, &wanted)?,
        "binary" => {
            let need = n
                .checked_mul(record)
                .ok_or_else(|| err(path, "POINTS is too large"))?;
            if body.len() < need {
                return Err(err(
                    path,
                    format!("binary data holds {} bytes, POINTS {n} × {record} needs {need}; the file is truncated", body.len()),
                ));
            }
            binary_values(&body[..need], &fields, n, &wanted, false)
        }
        "binary_compressed" => {
            if body.len() < 8 {
                return Err(err(
                    path,
                    "binary_compressed data lacks its two size words; the file is truncated",
                ));
            }
            let csize = u32::from_le_bytes([body[0], body[1], body[2], body[3]]) as usize;
            let rsize = u32::from_le_bytes([body[4], body[5], body[6], body[7]]) as usize;
            let need = n
                .checked_mul(record)
                .ok_or_else(|| err(path, "POINTS is too large"))?;
            if rsize != need {
                return Err(err(
                    path,
                    format!("binary_compressed raw size {rsize} ≠ POINTS {n} × {record}"),
                ));
            }
            if csize > body.len() - 8 {
                return Err(err(
                    path,
                    format!(
                        "binary_compressed size word says {csize} bytes, the file holds {}; the file is truncated",
                        body.len() - 8
                    ),
                ));
            }
            if rsize > csize.saturating_mul(88) {
                return Err(err(
                    path,
                    format!("binary_compressed raw size {rsize} cannot come from {csize} LZF bytes; the size words are corrupt"),
                ));
            }
            let raw = lzf_decompress(&body[8..8 + csize], rsize)
                .ok_or_else(|| err(path, "binary_compressed block is corrupt (LZF)"))?;
            binary_values(&raw, &fields, n, &wanted, true)
        }
        other => {
            return Err(err(
                path,
                format!("DATA `{other}` is not ascii, binary or binary_compressed"),
            ))
        }
    };
    let pts = (0..n)
        .map(|i| [values[0][i], values[1][i], values[2][i]])
        .collect();
    let normals = normal_idx.map(|_| {
        (0..n)
            .map(|i| [values[3][i], values[4][i], values[5][i]])
            .collect()
    });
    Ok(Raw {
        points: pts,
        normals,
    })
}

/// The first value of each wanted field for `n` ASCII rows.
fn ascii_values(
    path: &Path,
    body: &[u8],
    fields: &[Field],
    n: usize,
    wanted: &[usize],
) -> Result<Vec<Vec<Real>>, CloudError> {
    let text = std::str::from_utf8(body).map_err(|_| err(path, "ascii DATA is not text"))?;
    let starts: Vec<usize> = fields
        .iter()
        .scan(0, |acc, f| {
            let s = *acc;
            *acc = usize::wrapping_add(*acc, f.count);
            Some(s)
        })
        .collect();
    let width = fields.iter().fold(0usize, |a, f| a.wrapping_add(f.count));
    let mut out = vec![Vec::with_capacity(n); wanted.len()];
    let mut rows = 0usize;
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        if rows == n {
            break;
        }
        let vals: Vec<&str> = line.split_whitespace().collect();
        if vals.len() != width {
            return Err(err(
                path,
                format!(
                    "data row {rows}: {} values where the header declares {width}",
                    vals.len()
                ),
            ));
        }
        for (slot, &f) in wanted.iter().enumerate() {
            // Only a COUNT sum that wrapped round can miss; it is a bad header, not a panic.
            let Some(s) = vals.get(starts[f]) else {
                return Err(err(path, "header COUNT values are too large"));
            };
            // PCL writes "nan", which Rust parses like "NaN"; only junk fails here.
            let v = s.parse::<Real>().map_err(|_| {
                err(
                    path,
                    format!(
                        "data row {rows}: field {} `{s}` is not a number",
                        fields[f].name
                    ),
                )
            })?;
            out[slot].push(v);
        }
        rows += 1;
    }
    if rows < n {
        return Err(err(
            path,
            format!("ascii DATA has {rows} rows, POINTS says {n}; the file is truncated"),
        ));
    }
    Ok(out)
}

/// Decodes one value.
fn decode(b: &[u8], kind: Kind) -> Real {
    match (kind, b.len()) {
        (Kind::F, 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]).into(),
        (Kind::F, _) => f64::from_le_bytes(std::array::from_fn(|i| b[i])),
        (Kind::I, 1) => (b[0] as i8).into(),
        (Kind::I, 2) => i16::from_le_bytes([b[0], b[1]]).into(),
        (Kind::I, 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]).into(),
        (Kind::I, _) => i64::from_le_bytes(std::array::from_fn(|i| b[i])) as Real,
        (Kind::U, 1) => b[0].into(),
        (Kind::U, 2) => u16::from_le_bytes([b[0], b[1]]).into(),
        (Kind::U, 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]).into(),
        (Kind::U, _) => u64::from_le_bytes(std::array::from_fn(|i| b[i])) as Real,
    }
}

/// The first value of each wanted field from row-major (`binary`) or field-major
/// (`binary_compressed`) bytes, already checked to be `n × record` long.
fn binary_values(
    raw: &[u8],
    fields: &[Field],
    n: usize,
    wanted: &[usize],
    field_major: bool,
) -> Vec<Vec<Real>> {
    let record: usize = fields.iter().map(|f| f.size * f.count).sum();
    let mut offset = Vec::with_capacity(fields.len());
    let mut acc = 0usize;
    for f in fields {
        offset.push(acc);
        acc += f.size * f.count;
    }
    wanted
        .iter()
        .map(|&f| {
            let fd = &fields[f];
            (0..n)
                .map(|i| {
                    let at = if field_major {
                        n * offset[f] + i * fd.size * fd.count
                    } else {
                        i * record + offset[f]
                    };
                    decode(&raw[at..at + fd.size], fd.kind)
                })
                .collect()
        })
        .collect()
}

/// LZF decompression (liblzf's format, used by PCL): control byte `c < 32` copies `c + 1`
/// literals; otherwise a back-reference of length `(c >> 5) + 2` (7 means read one more length
/// byte) at distance `((c & 31) << 8) + next + 1`. `None` on corrupt input or size mismatch.
pub(crate) fn lzf_decompress(input: &[u8], out_len: usize) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(out_len);
    let mut i = 0;
    while i < input.len() {
        let c = input[i] as usize;
        i += 1;
        if c < 32 {
            let len = c + 1;
            out.extend_from_slice(input.get(i..i + len)?);
            i += len;
        } else {
            let mut len = c >> 5;
            if len == 7 {
                len += *input.get(i)? as usize;
                i += 1;
            }
            len += 2;
            let back = ((c & 31) << 8) + *input.get(i)? as usize + 1;
            i += 1;
            let start = out.len().checked_sub(back)?;
            for k in 0..len {
                out.push(out[start + k]);
            }
        }
        if out.len() > out_len {
            return None;
        }
    }
    (out.len() == out_len).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lzf_literal_and_back_reference() {
        // "abcabcabc": 3 literals then a back-reference of length 6 at distance 3.
        let input = [2, b'a', b'b', b'c', (4 << 5), 2];
        assert_eq!(lzf_decompress(&input, 9).unwrap(), b"abcabcabc");
        assert!(lzf_decompress(&input, 8).is_none());
        assert!(lzf_decompress(&[(1 << 5), 9], 3).is_none());
    }

    #[test]
    fn ascii_with_extra_fields() {
        let text = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n0.1 0.2 0.3 255\nnan nan nan 0\n";
        let raw = parse_pcd(Path::new("t.pcd"), text.as_bytes()).unwrap();
        assert_eq!(raw.points[0], [0.1, 0.2, 0.3]);
        assert!(raw.points[1][0].is_nan());
        assert!(raw.normals.is_none());
    }
}
