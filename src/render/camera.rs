//! The pinhole camera model of the overhead camera: where a world point lands
//! in the image. The renderer draws with exactly this model, and tests check
//! rendered features against it.

use nalgebra::{Isometry3, Matrix4, Perspective3, Point3, Vector3};

use crate::scene::Camera as CameraSpec;

/// Pose and intrinsics of one frame's camera (board frame, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// camera ← board (view transform), mm.
    pub camera_from_board: Isometry3<f64>,
    pub vertical_fov_rad: f64,
    pub width: u32,
    pub height: u32,
    /// Near and far planes, mm.
    pub near_mm: f64,
    pub far_mm: f64,
}

impl CameraModel {
    /// The scene's nominal camera, moved by a jitter (mm, radians about x, y, z).
    pub fn new(spec: &CameraSpec, jitter_mm: [f64; 3], jitter_rad: [f64; 3]) -> CameraModel {
        let p = spec.position_mm;
        let eye = Point3::new(
            p[0] + jitter_mm[0],
            p[1] + jitter_mm[1],
            p[2] + jitter_mm[2],
        );
        let t = spec.look_at_mm;
        let target = Point3::new(t[0] + jitter_mm[0], t[1] + jitter_mm[1], t[2]);
        let up = Vector3::new(spec.up[0], spec.up[1], spec.up[2]);
        let view = Isometry3::look_at_rh(&eye, &target, &up);
        let wobble = nalgebra::UnitQuaternion::from_euler_angles(
            jitter_rad[0],
            jitter_rad[1],
            jitter_rad[2],
        );
        let camera_from_board =
            Isometry3::from_parts(nalgebra::Translation3::identity(), wobble) * view;
        let dist = (eye - Point3::new(t[0], t[1], t[2])).norm();
        CameraModel {
            camera_from_board,
            vertical_fov_rad: spec.vertical_fov_deg.to_radians(),
            width: spec.resolution[0],
            height: spec.resolution[1],
            near_mm: (dist * 0.05).max(1.0),
            far_mm: dist * 3.0 + 1000.0,
        }
    }

    pub fn aspect(&self) -> f64 {
        self.width as f64 / self.height as f64
    }

    /// Projection matrix to wgpu clip space (depth 0..1), camera frame in mm.
    pub fn projection(&self) -> Matrix4<f64> {
        // nalgebra's perspective maps depth to −1..1; remap to 0..1 for wgpu.
        let gl = Perspective3::new(
            self.aspect(),
            self.vertical_fov_rad,
            self.near_mm,
            self.far_mm,
        )
        .to_homogeneous();
        #[rustfmt::skip]
        let fix = Matrix4::new(
            1.0, 0.0, 0.0, 0.0,
            0.0, 1.0, 0.0, 0.0,
            0.0, 0.0, 0.5, 0.5,
            0.0, 0.0, 0.0, 1.0,
        );
        fix * gl
    }

    /// clip ← board (mm).
    pub fn clip_from_board(&self) -> Matrix4<f64> {
        self.projection() * self.camera_from_board.to_homogeneous()
    }

    /// Pixel coordinates (x right, y down, pixel centres at +0.5) of a board-frame
    /// point in mm; `None` behind the camera.
    pub fn project(&self, p_mm: [f64; 3]) -> Option<[f64; 2]> {
        self.project_by(&self.clip_from_board(), p_mm)
    }

    /// [`CameraModel::project`] for many points, the matrix made once.
    pub fn projector(&self) -> impl Fn([f64; 3]) -> Option<[f64; 2]> + '_ {
        let clip = self.clip_from_board();
        move |p| self.project_by(&clip, p)
    }

    fn project_by(&self, clip_from_board: &Matrix4<f64>, p_mm: [f64; 3]) -> Option<[f64; 2]> {
        let c = clip_from_board * nalgebra::Vector4::new(p_mm[0], p_mm[1], p_mm[2], 1.0);
        if c.w <= 0.0 {
            return None;
        }
        let (x, y) = (c.x / c.w, c.y / c.w);
        Some([
            (x + 1.0) * 0.5 * self.width as f64,
            (1.0 - y) * 0.5 * self.height as f64,
        ])
    }
}
