//! The rasteriser: a pinhole camera, z-buffered flat-shaded triangles, the image and its PNG
//! encoding.
//!
//! # Camera
//! A pinhole camera at `eye` looking at `target`, with vertical field of view `fov_y` over an
//! image of `width × height` pixels. With the camera basis `r` (right), `u` (up), `f` (forward)
//! a world point `p` has camera coordinates `x = r·(p − eye)`, `y = u·(p − eye)`,
//! `z = f·(p − eye)` and lands on the image at
//!
//! ```text
//!   sx = W/2 + F · x / z,    sy = H/2 − F · y / z,    F = (H/2) / tan(fov_y / 2)   (pixels),
//! ```
//!
//! with pixel `(i, j)` covering `[i, i+1) × [j, j+1)` and sampled at its centre. Triangles are
//! clipped against the near plane `z = NEAR` before projection.
//!
//! # Visibility and shading
//! A pixel centre inside a projected triangle (all three barycentric weights ≥ 0) takes the
//! triangle's colour when its depth is nearer than the z-buffer's: the buffer stores `1/z`,
//! which is affine in screen space, so the interpolation is exact. Each triangle is shaded
//! flat, `c · (a + (1 − a) · max(0, n·l))`, with its normal `n` turned towards the camera
//! (two-sided, since scans have holes), ambient `a` and a light `l` above-left of the viewer.
//! Force arrows are drawn in a second layer: where the hand or object hides them they show
//! through, blended, so every force stays visible. Optional `s × s` supersampling averages
//! each pixel's block.

use super::RenderOptions;
use crate::math::{Point3, Real, Vec3};
use crate::viz::{write_atomic, VizError};
use std::path::Path;

/// Distance of the near clipping plane in front of the camera, metres.
pub const NEAR: Real = 1e-3;

/// The largest image side accepted, pixels.
pub const MAX_SIDE: u32 = 8192;

/// A world-space triangle with a linear RGB colour in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Corners, metres.
    pub vertices: [Point3; 3],
    /// Colour.
    pub color: [f32; 3],
}

/// A pinhole camera; see the module docs for the projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Centre of projection.
    pub eye: Point3,
    /// Right, up and forward unit vectors.
    basis: [Vec3; 3],
    /// Vertical field of view, radians.
    pub fov_y: Real,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Camera {
    /// A camera at `eye` looking at `target` with `up` pointing up in the image.
    pub fn look_at(
        eye: Point3,
        target: Point3,
        up: Vec3,
        fov_y: Real,
        width: u32,
        height: u32,
    ) -> Result<Self, VizError> {
        let what = "camera";
        check_size(width, height)?;
        if !(fov_y.is_finite() && fov_y > 1e-3 && fov_y < 3.0) {
            return Err(VizError::invalid(
                what,
                format!("field of view {fov_y} rad; give one between 0.001 and 3 rad"),
            ));
        }
        let forward = target - eye;
        if !(forward.iter().all(|x| x.is_finite()) && forward.norm() > 1e-9) {
            return Err(VizError::invalid(
                what,
                "eye and target coincide or are not finite",
            ));
        }
        let f = forward.normalize();
        let right = f.cross(&up);
        if right.norm().is_nan() || right.norm() <= 1e-9 {
            return Err(VizError::invalid(
                what,
                "the up vector is parallel to the viewing direction",
            ));
        }
        let r = right.normalize();
        let u = r.cross(&f);
        Ok(Self {
            eye,
            basis: [r, u, f],
            fov_y,
            width,
            height,
        })
    }

    /// Focal length F in pixels.
    pub fn focal_px(&self) -> Real {
        0.5 * self.height as Real / (0.5 * self.fov_y).tan()
    }

    /// Camera coordinates (x right, y up, z forward) of world point `p`.
    pub fn to_camera(&self, p: &Point3) -> Vec3 {
        let d = p - self.eye;
        Vec3::new(
            self.basis[0].dot(&d),
            self.basis[1].dot(&d),
            self.basis[2].dot(&d),
        )
    }

    /// Image position `(sx, sy)` in pixels and depth z of world point `p`; `None` behind the
    /// near plane.
    pub fn project(&self, p: &Point3) -> Option<(Real, Real, Real)> {
        let c = self.to_camera(p);
        (c.z >= NEAR).then(|| self.project_camera(&c, 1))
    }

    /// Projection of camera-space point `c` into an image `scale` times larger.
    fn project_camera(&self, c: &Vec3, scale: u32) -> (Real, Real, Real) {
        let s = scale as Real;
        let f = self.focal_px() * s;
        (
            0.5 * self.width as Real * s + f * c.x / c.z,
            0.5 * self.height as Real * s - f * c.y / c.z,
            c.z,
        )
    }

    /// The world direction towards the light: above and to the left of the viewer.
    fn light(&self) -> Vec3 {
        let [r, u, f] = self.basis;
        (-f + 0.9 * u - 0.5 * r).normalize()
    }
}

pub(super) fn check_size(width: u32, height: u32) -> Result<(), VizError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(VizError::invalid(
            "image size",
            format!("{width} × {height} pixels; each side must be 1 to {MAX_SIDE}"),
        ));
    }
    Ok(())
}

/// An 8-bit RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width · height · 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The colour of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Images of equal height placed left to right.
    ///
    /// # Panics
    /// When the heights differ: a programming error, not bad data.
    pub fn side_by_side(images: &[Image]) -> Image {
        let height = images.first().map_or(0, |i| i.height);
        assert!(
            images.iter().all(|i| i.height == height),
            "side_by_side needs images of equal height"
        );
        let width = images.iter().map(|i| i.width).sum();
        let mut rgb = Vec::with_capacity(3 * width as usize * height as usize);
        for y in 0..height as usize {
            for img in images {
                let row = 3 * img.width as usize;
                rgb.extend_from_slice(&img.rgb[y * row..(y + 1) * row]);
            }
        }
        Image { width, height, rgb }
    }

    /// The image as PNG bytes (8-bit RGB).
    pub fn encode_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header()?;
            w.write_image_data(&self.rgb)?;
            w.finish()?;
        }
        Ok(out)
    }

    /// Writes the image to `path` as a PNG, atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), VizError> {
        let bytes = self.encode_png().map_err(|source| VizError::Png {
            path: path.to_path_buf(),
            source,
        })?;
        write_atomic(path, &bytes)
    }
}

/// A colour buffer with its z-buffer (`1/z`, 0 = empty).
struct Layer {
    width: usize,
    height: usize,
    color: Vec<[f32; 3]>,
    inv_depth: Vec<f32>,
}

impl Layer {
    fn new(width: usize, height: usize, background: [f32; 3]) -> Self {
        Self {
            width,
            height,
            color: vec![background; width * height],
            inv_depth: vec![0.0; width * height],
        }
    }

    /// Draws `tri` seen by `camera` into this layer, `scale` times the camera's resolution.
    fn draw(&mut self, tri: &Triangle, camera: &Camera, scale: u32, ambient: f32) {
        let [a, b, c] = tri.vertices;
        let mut n = (b - a).cross(&(c - a));
        let len = n.norm();
        if len.is_nan() || len <= 0.0 {
            return;
        }
        n /= len;
        if n.dot(&(camera.eye - a)) < 0.0 {
            n = -n;
        }
        let lambert = n.dot(&camera.light()).max(0.0) as f32;
        let k = ambient + (1.0 - ambient) * lambert;
        let color = tri.color.map(|ch| (ch * k).clamp(0.0, 1.0));

        let poly = clip_near(&tri.vertices.map(|v| camera.to_camera(&v)));
        if poly.len() < 3 {
            return;
        }
        let screen: Vec<(Real, Real, Real)> = poly
            .iter()
            .map(|v| camera.project_camera(v, scale))
            .collect();
        for i in 1..screen.len() - 1 {
            self.fill(&[screen[0], screen[i], screen[i + 1]], color);
        }
    }

    /// Scan-converts one projected triangle with constant colour.
    fn fill(&mut self, p: &[(Real, Real, Real); 3], color: [f32; 3]) {
        let edge = |a: (Real, Real, Real), b: (Real, Real, Real), x: Real, y: Real| {
            (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
        };
        let area = edge(p[0], p[1], p[2].0, p[2].1);
        if area.is_nan() || area.abs() <= 1e-12 {
            return;
        }
        let min_x = p.iter().map(|v| v.0).fold(Real::INFINITY, Real::min);
        let max_x = p.iter().map(|v| v.0).fold(Real::NEG_INFINITY, Real::max);
        let min_y = p.iter().map(|v| v.1).fold(Real::INFINITY, Real::min);
        let max_y = p.iter().map(|v| v.1).fold(Real::NEG_INFINITY, Real::max);
        // Pixel i is sampled at i + 0.5: the covered columns are ceil(min − 0.5)..=floor(max − 0.5).
        let x0 = (min_x - 0.5).ceil().max(0.0) as usize;
        let y0 = (min_y - 0.5).ceil().max(0.0) as usize;
        let x1 = ((max_x - 0.5).floor()).min(self.width as Real - 1.0);
        let y1 = ((max_y - 0.5).floor()).min(self.height as Real - 1.0);
        if x1 < 0.0 || y1 < 0.0 {
            return;
        }
        let (x1, y1) = (x1 as usize, y1 as usize);
        let inv_z = [1.0 / p[0].2, 1.0 / p[1].2, 1.0 / p[2].2];
        for y in y0..=y1 {
            let py = y as Real + 0.5;
            for x in x0..=x1 {
                let px = x as Real + 0.5;
                let w0 = edge(p[1], p[2], px, py) / area;
                let w1 = edge(p[2], p[0], px, py) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let d = (w0 * inv_z[0] + w1 * inv_z[1] + w2 * inv_z[2]) as f32;
                let i = y * self.width + x;
                if d > self.inv_depth[i] {
                    self.inv_depth[i] = d;
                    self.color[i] = color;
                }
            }
        }
    }
}

/// Clips a camera-space triangle against the near plane z = [`NEAR`] (Sutherland–Hodgman).
fn clip_near(tri: &[Vec3; 3]) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(4);
    for i in 0..3 {
        let (a, b) = (tri[i], tri[(i + 1) % 3]);
        let (ina, inb) = (a.z >= NEAR, b.z >= NEAR);
        if ina {
            out.push(a);
        }
        if ina != inb {
            let t = (NEAR - a.z) / (b.z - a.z);
            out.push(a + (b - a) * t);
        }
    }
    out
}

/// Renders `triangles` seen by `camera`; `overlay` triangles (force arrows) are drawn on top
/// of what hides them when `xray` is set, blended 50 % there.
pub fn render_triangles(
    triangles: &[Triangle],
    overlay: &[Triangle],
    camera: &Camera,
    options: &RenderOptions,
) -> Image {
    let s = options.supersample.clamp(1, 4);
    let (w, h) = ((camera.width * s) as usize, (camera.height * s) as usize);
    let mut scene = Layer::new(w, h, options.background);
    for t in triangles {
        scene.draw(t, camera, s, options.ambient);
    }
    if options.xray_arrows {
        let mut top = Layer::new(w, h, options.background);
        for t in overlay {
            top.draw(t, camera, s, options.ambient);
        }
        for i in 0..w * h {
            if top.inv_depth[i] > 0.0 {
                scene.color[i] = if top.inv_depth[i] >= scene.inv_depth[i] {
                    top.color[i]
                } else {
                    let (a, b) = (scene.color[i], top.color[i]);
                    [0, 1, 2].map(|k| 0.5 * a[k] + 0.5 * b[k])
                };
            }
        }
    } else {
        for t in overlay {
            scene.draw(t, camera, s, options.ambient);
        }
    }
    let (ow, oh) = (camera.width as usize, camera.height as usize);
    let mut rgb = Vec::with_capacity(3 * ow * oh);
    let n = (s * s) as f32;
    for y in 0..oh {
        for x in 0..ow {
            let mut acc = [0.0f32; 3];
            for dy in 0..s as usize {
                for dx in 0..s as usize {
                    let c = scene.color[(y * s as usize + dy) * w + x * s as usize + dx];
                    for k in 0..3 {
                        acc[k] += c[k];
                    }
                }
            }
            rgb.extend(acc.map(|v| (255.0 * v / n).round().clamp(0.0, 255.0) as u8));
        }
    }
    Image {
        width: camera.width,
        height: camera.height,
        rgb,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Iso3;
    use crate::viz::render::tessellate::box_triangles;

    fn plain() -> RenderOptions {
        RenderOptions {
            supersample: 1,
            background: [0.0, 0.0, 0.0],
            xray_arrows: false,
            ..RenderOptions::default()
        }
    }

    fn covered(img: &Image) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for y in 0..img.height {
            for x in 0..img.width {
                if img.pixel(x, y) != [0, 0, 0] {
                    out.push((x, y));
                }
            }
        }
        out
    }

    /// A cube of half side a at the origin seen from (0, 0, d) straight down: its silhouette
    /// is the top face at depth d − a, a square of half side F·a/(d − a) pixels about the
    /// image centre; pixel i is covered when its centre i + ½ lies inside.
    #[test]
    fn a_cube_covers_its_analytic_square() {
        let (w, h, a, d) = (200u32, 150u32, 0.1, 1.0);
        let fov = 60f64.to_radians();
        let cam = Camera::look_at(
            Point3::new(0.0, 0.0, d),
            Point3::origin(),
            Vec3::y(),
            fov,
            w,
            h,
        )
        .unwrap();
        let cube = box_triangles(&Iso3::identity(), &Vec3::repeat(a), [1.0, 1.0, 1.0]);
        let img = render_triangles(&cube, &[], &cam, &plain());
        let f = 0.5 * h as Real / (0.5 * fov).tan();
        let s = f * a / (d - a);
        let range = |c: Real| ((c - s - 0.5).ceil() as i64, (c + s - 0.5).floor() as i64);
        let (x0, x1) = range(0.5 * w as Real);
        let (y0, y1) = range(0.5 * h as Real);
        let px = covered(&img);
        let bx0 = px.iter().map(|p| p.0).min().unwrap() as i64;
        let bx1 = px.iter().map(|p| p.0).max().unwrap() as i64;
        let by0 = px.iter().map(|p| p.1).min().unwrap() as i64;
        let by1 = px.iter().map(|p| p.1).max().unwrap() as i64;
        for (got, want) in [(bx0, x0), (bx1, x1), (by0, y0), (by1, y1)] {
            assert!(
                (got - want).abs() <= 1,
                "bounds {bx0}..{bx1} × {by0}..{by1}, analytic {x0}..{x1} × {y0}..{y1}"
            );
        }
        let expected = ((x1 - x0 + 1) * (y1 - y0 + 1)) as usize;
        // Filled solid: no holes inside the square, within one perimeter of pixels.
        let perimeter = 2 * (x1 - x0 + y1 - y0 + 2) as usize;
        assert!(
            px.len().abs_diff(expected) <= perimeter / 2,
            "{} pixels, analytic {expected}",
            px.len()
        );
        // The top face is lit (the light is above, facing it) and uniform: flat shading.
        let c = img.pixel(w / 2, h / 2);
        assert!(c.iter().all(|&v| v > 80), "{c:?}");
        assert_eq!(img.pixel(x0 as u32 + 2, y0 as u32 + 2), c);
    }

    fn quad(z: Real, half: Real, color: [f32; 3]) -> Vec<Triangle> {
        let p = |x: Real, y: Real| Point3::new(x, y, z);
        vec![
            Triangle {
                vertices: [p(-half, -half), p(half, -half), p(half, half)],
                color,
            },
            Triangle {
                vertices: [p(-half, -half), p(half, half), p(-half, half)],
                color,
            },
        ]
    }

    #[test]
    fn the_nearer_surface_wins_whatever_the_drawing_order() {
        let cam = Camera::look_at(
            Point3::new(0.0, 0.0, 1.0),
            Point3::origin(),
            Vec3::y(),
            1.0,
            64,
            64,
        )
        .unwrap();
        let near = quad(0.2, 0.1, [1.0, 0.0, 0.0]);
        let far = quad(0.0, 0.3, [0.0, 0.0, 1.0]);
        for order in [[&near, &far], [&far, &near]] {
            let tris: Vec<Triangle> = order.into_iter().flatten().copied().collect();
            let img = render_triangles(&tris, &[], &cam, &plain());
            let [r, g, b] = img.pixel(32, 32);
            assert!(r > 50 && g == 0 && b == 0, "centre {:?}", [r, g, b]);
            // Outside the near quad's footprint the far one shows.
            let [r, _, b] = img.pixel(32, 20);
            assert!(b > 50 && r == 0, "edge {:?}", [r, b]);
        }
        // With x-ray, a hidden overlay blends over what hides it.
        let opts = RenderOptions {
            xray_arrows: true,
            ..plain()
        };
        let img = render_triangles(&near, &quad(0.0, 0.05, [0.0, 1.0, 0.0]), &cam, &opts);
        let [r, g, _] = img.pixel(32, 32);
        assert!(r > 20 && g > 20, "blended {:?}", [r, g]);
    }

    #[test]
    fn a_triangle_through_the_near_plane_is_clipped_not_dropped() {
        let cam = Camera::look_at(
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, -1.0),
            Vec3::y(),
            1.0,
            64,
            64,
        )
        .unwrap();
        // A floor strip from behind the camera to far in front, 0.1 m below the eye.
        let tri = Triangle {
            vertices: [
                Point3::new(-1.0, -0.1, 1.0),
                Point3::new(1.0, -0.1, 1.0),
                Point3::new(0.0, -0.1, -5.0),
            ],
            color: [1.0, 1.0, 1.0],
        };
        let img = render_triangles(&[tri], &[], &cam, &plain());
        let px = covered(&img);
        assert!(
            !px.is_empty() && px.iter().all(|p| p.1 >= 32),
            "{} pixels",
            px.len()
        );
        assert!(cam.project(&Point3::new(0.0, 0.0, 1.0)).is_none());
    }
}
