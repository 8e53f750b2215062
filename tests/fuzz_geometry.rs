//! Fuzzing the geometry file readers: for OBJ, STL (ASCII and binary), PLY (ASCII and binary,
//! mesh and cloud), PCD (`ascii`, `binary`, `binary_compressed`) and xyz, 10,000 seeded
//! variants of a small valid file each must load or give a typed error: no panic, and no
//! variant may allocate more than [`MAX_BYTES`].

mod fuzz_common;

use dexgrasp::geometry::cloud::load_cloud;
use dexgrasp::geometry::mesh_io::load_mesh;
use fuzz_common::{fuzz, CountingAlloc};
use std::fmt::Write as _;
use std::path::Path;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const VARIANTS: usize = 10_000;
const MAX_BYTES: usize = 64 << 20;

/// A closed lat-long sphere of radius 5 cm centred 6 cm above the table: 20 vertices and 36
/// triangles, small enough that one load takes microseconds.
fn sphere() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (rings, sectors) = (4u32, 6u32);
    let r = 0.05f32;
    let mut v = vec![[0.0, 0.0, 0.06 + r]];
    for i in 1..rings {
        let th = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..sectors {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / sectors as f32;
            v.push([
                r * th.sin() * ph.cos(),
                r * th.sin() * ph.sin(),
                0.06 + r * th.cos(),
            ]);
        }
    }
    v.push([0.0, 0.0, 0.06 - r]);
    let bottom = v.len() as u32 - 1;
    let at = |i: u32, j: u32| 1 + (i - 1) * sectors + j % sectors;
    let mut f = Vec::new();
    for j in 0..sectors {
        f.push([0, at(1, j), at(1, j + 1)]);
        f.push([bottom, at(rings - 1, j + 1), at(rings - 1, j)]);
        for i in 1..rings - 1 {
            f.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            f.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    (v, f)
}

fn obj() -> Vec<u8> {
    let (v, f) = sphere();
    let mut s = String::new();
    for p in &v {
        writeln!(s, "v {} {} {}", p[0], p[1], p[2]).unwrap();
    }
    for t in &f {
        writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    s.into_bytes()
}

fn stl_ascii() -> Vec<u8> {
    let (v, f) = sphere();
    let mut s = String::from("solid s\n");
    for t in &f {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in t {
            let p = v[i as usize];
            writeln!(s, "   vertex {} {} {}", p[0], p[1], p[2]).unwrap();
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid s\n");
    s.into_bytes()
}

fn stl_binary() -> Vec<u8> {
    let (v, f) = sphere();
    let mut b = vec![0u8; 80];
    b.extend_from_slice(&(f.len() as u32).to_le_bytes());
    for t in &f {
        b.extend_from_slice(&[0u8; 12]);
        for &i in t {
            for c in v[i as usize] {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0, 0]);
    }
    b
}

fn ply_mesh(binary: bool) -> Vec<u8> {
    let (v, f) = sphere();
    let format = if binary {
        "binary_little_endian"
    } else {
        "ascii"
    };
    let mut b = format!(
        "ply\nformat {format} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        v.len(),
        f.len()
    )
    .into_bytes();
    for p in &v {
        if binary {
            p.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
        } else {
            b.extend_from_slice(format!("{} {} {}\n", p[0], p[1], p[2]).as_bytes());
        }
    }
    for t in &f {
        if binary {
            b.push(3);
            t.iter()
                .for_each(|&i| b.extend_from_slice(&(i as i32).to_le_bytes()));
        } else {
            b.extend_from_slice(format!("3 {} {} {}\n", t[0], t[1], t[2]).as_bytes());
        }
    }
    b
}

/// The sphere's vertices with outward normals: `[x, y, z, nx, ny, nz]`.
fn cloud_points() -> Vec<[f32; 6]> {
    sphere()
        .0
        .iter()
        .map(|p| {
            let n = [p[0] / 0.05, p[1] / 0.05, (p[2] - 0.06) / 0.05];
            [p[0], p[1], p[2], n[0], n[1], n[2]]
        })
        .collect()
}

fn ply_cloud(binary: bool) -> Vec<u8> {
    let pts = cloud_points();
    let format = if binary {
        "binary_little_endian"
    } else {
        "ascii"
    };
    let mut b = format!("ply\nformat {format} 1.0\nelement vertex {}\n", pts.len()).into_bytes();
    for k in ["x", "y", "z", "nx", "ny", "nz"] {
        b.extend_from_slice(format!("property float {k}\n").as_bytes());
    }
    b.extend_from_slice(b"end_header\n");
    for p in &pts {
        if binary {
            p.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
        } else {
            let row: Vec<String> = p.iter().map(|c| c.to_string()).collect();
            b.extend_from_slice(format!("{}\n", row.join(" ")).as_bytes());
        }
    }
    b
}

fn pcd(data: &str) -> Vec<u8> {
    let pts = cloud_points();
    let mut b = format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z normal_x normal_y normal_z\nSIZE 4 4 4 4 4 4\nTYPE F F F F F F\nCOUNT 1 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        n = pts.len()
    )
    .into_bytes();
    match data {
        "ascii" => {
            for p in &pts {
                let row: Vec<String> = p.iter().map(|c| c.to_string()).collect();
                b.extend_from_slice(format!("{}\n", row.join(" ")).as_bytes());
            }
        }
        "binary" => {
            for p in &pts {
                p.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
            }
        }
        _ => {
            // Field-major raw bytes, stored as LZF literal runs (at most 32 bytes each).
            let mut raw = Vec::new();
            for k in 0..6 {
                pts.iter()
                    .for_each(|p| raw.extend_from_slice(&p[k].to_le_bytes()));
            }
            let mut lzf = Vec::new();
            for chunk in raw.chunks(32) {
                lzf.push(chunk.len() as u8 - 1);
                lzf.extend_from_slice(chunk);
            }
            b.extend_from_slice(&(lzf.len() as u32).to_le_bytes());
            b.extend_from_slice(&(raw.len() as u32).to_le_bytes());
            b.extend_from_slice(&lzf);
        }
    }
    b
}

fn xyz() -> Vec<u8> {
    let mut s = String::from("# x y z nx ny nz\n");
    for p in cloud_points() {
        writeln!(s, "{} {} {}, {} {} {}", p[0], p[1], p[2], p[3], p[4], p[5]).unwrap();
    }
    s.into_bytes()
}

/// Fuzzes one format through the path-taking loader, one reused file per format, and
/// checks that the valid file loads and that some variants still do (the mutator is not only
/// producing garbage) while others do not.
fn run(name: &str, ext: &str, valid: Vec<u8>, seed: u64, load: fn(&Path) -> bool) {
    // tmpfs where there is one: ext4 flushes a file truncated and rewritten at every close,
    // which makes 10,000 rewrites take a minute instead of a second.
    let shm = Path::new("/dev/shm");
    let dir = if shm.is_dir() {
        tempfile::tempdir_in(shm)
    } else {
        tempfile::tempdir()
    }
    .unwrap();
    let path = dir.path().join(format!("f.{ext}"));
    std::fs::write(&path, &valid).unwrap();
    assert!(load(&path), "{name}: the valid seed file does not load");
    let parsed = fuzz(name, &[&valid], seed, VARIANTS, MAX_BYTES, |v| {
        std::fs::write(&path, v).unwrap();
        load(&path)
    });
    assert!(
        parsed > 0 && parsed < VARIANTS,
        "{name}: {parsed} of {VARIANTS} variants loaded"
    );
}

fn mesh(path: &Path) -> bool {
    load_mesh(path, 1.0).is_ok()
}

fn cloud(path: &Path) -> bool {
    load_cloud(path, 1.0).is_ok()
}

#[test]
fn fuzz_obj() {
    run("obj", "obj", obj(), 101, mesh);
}

#[test]
fn fuzz_stl_ascii() {
    run("stl_ascii", "stl", stl_ascii(), 102, mesh);
}

#[test]
fn fuzz_stl_binary() {
    run("stl_binary", "stl", stl_binary(), 103, mesh);
}

#[test]
fn fuzz_ply_mesh_ascii() {
    run("ply_mesh_ascii", "ply", ply_mesh(false), 104, mesh);
}

#[test]
fn fuzz_ply_mesh_binary() {
    run("ply_mesh_binary", "ply", ply_mesh(true), 105, mesh);
}

#[test]
fn fuzz_ply_cloud_ascii() {
    run("ply_cloud_ascii", "ply", ply_cloud(false), 106, cloud);
}

#[test]
fn fuzz_ply_cloud_binary() {
    run("ply_cloud_binary", "ply", ply_cloud(true), 107, cloud);
}

#[test]
fn fuzz_pcd_ascii() {
    run("pcd_ascii", "pcd", pcd("ascii"), 108, cloud);
}

#[test]
fn fuzz_pcd_binary() {
    run("pcd_binary", "pcd", pcd("binary"), 109, cloud);
}

#[test]
fn fuzz_pcd_binary_compressed() {
    run(
        "pcd_compressed",
        "pcd",
        pcd("binary_compressed"),
        110,
        cloud,
    );
}

#[test]
fn fuzz_xyz() {
    run("xyz", "xyz", xyz(), 111, cloud);
}
