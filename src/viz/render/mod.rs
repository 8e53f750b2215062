//! A software rasteriser: z-buffered, flat Lambert-shaded triangles to a PNG.
//!
//! | file | content |
//! |---|---|
//! | [`raster`] | the camera, the z-buffered triangle fill, the image and its PNG encoding |
//! | [`tessellate`] | boxes, spheres, arrows, the table and meshes as triangles |
//! | [`framing`] | the two cameras around a grasp, the side-by-side picture, the PNG file |

pub mod framing;
pub mod raster;
pub mod tessellate;

pub use framing::{frame_cameras, png_name, render_grasp_png, render_views};
pub use raster::{render_triangles, Camera, Image, Triangle, MAX_SIDE, NEAR};
pub use tessellate::{
    arrow_triangles, box_triangles, mesh_triangles, sphere_triangles, table_triangles, FrameParts,
};

use super::foxglove::SceneStyle;
use super::VizError;
use crate::math::Real;
use raster::check_size;

/// Settings of the renderer.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Width of one view, pixels.
    pub width: u32,
    /// Height of one view, pixels.
    pub height: u32,
    /// Vertical field of view, degrees.
    pub fov_y_deg: Real,
    /// Each pixel averages `supersample²` samples (1 = none, at most 4).
    pub supersample: u32,
    /// Background colour.
    pub background: [f32; 3],
    /// Ambient fraction of the shading, in [0, 1].
    pub ambient: f32,
    /// Let force arrows show through whatever hides them (blended).
    pub xray_arrows: bool,
    /// Segments around a sphere or an arrow.
    pub segments: usize,
    /// Colours and sizes.
    pub style: SceneStyle,
    /// The two viewpoints as (azimuth, elevation) in degrees; azimuth is measured in the
    /// table plane from the direction in which the hand lies as seen from the object.
    pub views: [(Real, Real); 2],
}

impl Default for RenderOptions {
    /// 640 × 480 per view, 40° field of view, 2 × 2 supersampling, two oblique views from
    /// either side of the hand.
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fov_y_deg: 40.0,
            supersample: 2,
            background: [0.14, 0.15, 0.18],
            ambient: 0.3,
            xray_arrows: true,
            segments: 20,
            style: SceneStyle::default(),
            views: [(65.0, 30.0), (-115.0, 25.0)],
        }
    }
}

impl RenderOptions {
    fn check(&self) -> Result<(), VizError> {
        check_size(self.width, self.height)?;
        let what = "render options";
        if !(1..=4).contains(&self.supersample) {
            return Err(VizError::invalid(
                what,
                format!("supersample {}; give 1 to 4", self.supersample),
            ));
        }
        if !(self.fov_y_deg.is_finite() && self.fov_y_deg > 1.0 && self.fov_y_deg < 170.0) {
            return Err(VizError::invalid(
                what,
                format!(
                    "field of view {}°; give 1° to 170°, e.g. 40",
                    self.fov_y_deg
                ),
            ));
        }
        if self.segments < 3 {
            return Err(VizError::invalid(
                what,
                format!("{} segments; give at least 3", self.segments),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Point3, Vec3};

    #[test]
    fn bad_cameras_and_options_are_errors_that_say_why() {
        let up = Vec3::z();
        let e = Camera::look_at(Point3::origin(), Point3::origin(), up, 1.0, 10, 10).unwrap_err();
        assert!(e.to_string().contains("eye and target"), "{e}");
        let e = Camera::look_at(
            Point3::origin(),
            Point3::new(0.0, 0.0, -1.0),
            up,
            1.0,
            10,
            10,
        )
        .unwrap_err();
        assert!(e.to_string().contains("parallel"), "{e}");
        let e = Camera::look_at(
            Point3::origin(),
            Point3::new(1.0, 0.0, 0.0),
            up,
            Real::NAN,
            10,
            10,
        )
        .unwrap_err();
        assert!(e.to_string().contains("field of view"), "{e}");
        let e = Camera::look_at(Point3::origin(), Point3::new(1.0, 0.0, 0.0), up, 1.0, 0, 10)
            .unwrap_err();
        assert!(e.to_string().contains("image size"), "{e}");
        for (opts, word) in [
            (
                RenderOptions {
                    supersample: 9,
                    ..RenderOptions::default()
                },
                "supersample",
            ),
            (
                RenderOptions {
                    fov_y_deg: 0.0,
                    ..RenderOptions::default()
                },
                "field of view",
            ),
            (
                RenderOptions {
                    height: 100_000,
                    ..RenderOptions::default()
                },
                "image size",
            ),
            (
                RenderOptions {
                    segments: 2,
                    ..RenderOptions::default()
                },
                "segments",
            ),
        ] {
            let e = opts.check().unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
    }
}
