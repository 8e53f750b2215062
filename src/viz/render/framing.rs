//! Grasp framing: two cameras placed around a grasp, its two views rendered side by side, and
//! the picture written to a PNG file.

use super::raster::{render_triangles, Camera, Image};
use super::tessellate::FrameParts;
use super::RenderOptions;
use crate::math::{Point3, Real, Vec3};
use crate::viz::scene::GraspFrame;
use crate::viz::VizError;
use std::path::{Path, PathBuf};

/// The two cameras of `options.views`, framed on the object, the hand and the arrows: each
/// looks at the centre of their bounding box from far enough that the bounding sphere fits
/// the narrower field of view.
pub fn frame_cameras(frame: &GraspFrame, options: &RenderOptions) -> Result<[Camera; 2], VizError> {
    options.check()?;
    let (mut lo, mut hi) = frame.bounds();
    let scale = options.style.metres_per_newton(frame);
    for c in &frame.contacts {
        if let Some((tail, ..)) = options.style.force_arrow(c, scale) {
            lo = lo.inf(&tail);
            hi = hi.sup(&tail);
        }
    }
    let center = nalgebra::center(&lo, &hi);
    let radius = 0.5 * (hi - lo).norm();
    let object_center = frame.body_to_world
        * nalgebra::center(
            &frame.mesh.aabb().map_or(Point3::origin(), |b| b.0),
            &frame.mesh.aabb().map_or(Point3::origin(), |b| b.1),
        );
    let hand_center = if frame.hand.is_empty() {
        object_center + Vec3::x()
    } else {
        Point3::from(
            frame
                .hand
                .iter()
                .map(|p| p.pose.translation.vector)
                .sum::<Vec3>()
                / frame.hand.len() as Real,
        )
    };
    let toward_hand = hand_center - object_center;
    let base = if toward_hand.xy().norm() > 1e-6 {
        toward_hand.y.atan2(toward_hand.x)
    } else {
        0.0
    };
    let fov_y = options.fov_y_deg.to_radians();
    let fov_x = 2.0 * ((0.5 * fov_y).tan() * options.width as Real / options.height as Real).atan();
    let distance = 1.05 * radius.max(1e-3) / (0.5 * fov_y.min(fov_x)).sin();
    let camera = |(az, el): (Real, Real)| {
        let (az, el) = (base + az.to_radians(), el.to_radians());
        let dir = Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        Camera::look_at(
            center + distance * dir,
            center,
            Vec3::z(),
            fov_y,
            options.width,
            options.height,
        )
    };
    Ok([camera(options.views[0])?, camera(options.views[1])?])
}

/// The frame from both viewpoints, side by side (`2 · width × height`).
pub fn render_views(frame: &GraspFrame, options: &RenderOptions) -> Result<Image, VizError> {
    let cameras = frame_cameras(frame, options)?;
    let parts = FrameParts::new(frame, &options.style, options.segments);
    let solid = parts.solid();
    let views: Vec<Image> = cameras
        .iter()
        .map(|c| render_triangles(&solid, &parts.arrows, c, options))
        .collect();
    Ok(Image::side_by_side(&views))
}

/// The file name of grasp `index`'s picture: `grasp_007.png`.
pub fn png_name(index: usize) -> String {
    format!("grasp_{index:03}.png")
}

/// Renders `frame` from two viewpoints side by side and writes it to `dir/grasp_NNN.png`
/// (creating `dir`), atomically. Returns the file's path.
pub fn render_grasp_png(
    dir: &Path,
    index: usize,
    frame: &GraspFrame,
    options: &RenderOptions,
) -> Result<PathBuf, VizError> {
    std::fs::create_dir_all(dir).map_err(|source| VizError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join(png_name(index));
    render_views(frame, options)?.write_png(&path)?;
    Ok(path)
}
