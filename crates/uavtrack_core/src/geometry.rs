//! Frames, poses, the camera model and the egocentric transforms.
//!
//! World frame: x east, y north, z up (metres); yaw is counter-clockwise from +x.
//! UAV body frame: x forward, y left, z up (pitch and roll of the body are fixed at zero).
//! Camera optical frame: x right, y down, z forward (the pinhole convention for pixels).

use rapier3d::math::Vector;
use serde::{Deserialize, Serialize};

pub type Vec3 = Vector;

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f32) -> f32 {
    let mut x = a % std::f32::consts::TAU;
    if x <= -std::f32::consts::PI {
        x += std::f32::consts::TAU;
    } else if x > std::f32::consts::PI {
        x -= std::f32::consts::TAU;
    }
    x
}

/// A 4-DoF pose: position and yaw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Pose4 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub yaw: f32,
}

impl Pose4 {
    pub const fn new(x: f32, y: f32, z: f32, yaw: f32) -> Self {
        Self { x, y, z, yaw }
    }

    pub fn position(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.z)
    }

    /// Expresses a world point in this pose's body frame (FLU).
    pub fn world_to_body(&self, p: Vec3) -> Vec3 {
        let (s, c) = self.yaw.sin_cos();
        let d = p - self.position();
        Vec3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }

    /// Maps a body-frame point (FLU) to the world.
    pub fn body_to_world(&self, b: Vec3) -> Vec3 {
        let (s, c) = self.yaw.sin_cos();
        Vec3::new(
            self.x + c * b.x - s * b.y,
            self.y + s * b.x + c * b.y,
            self.z + b.z,
        )
    }

    /// The pose reached by an egocentric displacement `[dx, dy, dz, dyaw]` from this pose.
    pub fn compose(&self, d: [f32; 4]) -> Pose4 {
        let p = self.body_to_world(Vec3::new(d[0], d[1], d[2]));
        Pose4::new(p.x, p.y, p.z, wrap_angle(self.yaw + d[3]))
    }

    /// The egocentric displacement from this pose to `other` (inverse of [`Pose4::compose`]).
    pub fn relative(&self, other: &Pose4) -> [f32; 4] {
        let b = self.world_to_body(other.position());
        [b.x, b.y, b.z, wrap_angle(other.yaw - self.yaw)]
    }
}

/// A 3x3 rotation stored row-major; rows are the target frame's axes in the source frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotation3 {
    pub rows: [Vec3; 3],
}

impl Rotation3 {
    /// World-to-camera rotation (optical frame) for a camera with the given Euler angles.
    ///
    /// `yaw` turns about world z, `pitch` is the elevation of the optical axis (negative looks
    /// down) and `roll` turns about the optical axis, applied in that order (the paper's
    /// (roll, yaw, pitch) composition).
    pub fn world_to_camera(roll: f32, yaw: f32, pitch: f32) -> Self {
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        let forward = Vec3::new(cp * cy, cp * sy, sp);
        let left0 = Vec3::new(-sy, cy, 0.0);
        let up0 = forward.cross(left0);
        let (sr, cr) = roll.sin_cos();
        // Roll turns left/up about the forward axis.
        let left = left0 * cr + up0 * sr;
        let up = up0 * cr - left0 * sr;
        Self {
            rows: [-left, -up, forward],
        }
    }

    pub fn apply(&self, v: Vec3) -> Vec3 {
        Vec3::new(
            self.rows[0].dot(v),
            self.rows[1].dot(v),
            self.rows[2].dot(v),
        )
    }

    /// The transpose applied to `v` (camera-to-world for a world-to-camera rotation).
    pub fn apply_inverse(&self, v: Vec3) -> Vec3 {
        self.rows[0] * v.x + self.rows[1] * v.y + self.rows[2] * v.z
    }
}

/// The forward camera of the paper: 800x600, 135 deg horizontal FOV, 0.5 m below the UAV centre,
/// pitched -15 deg, yaw 0, roll 0 relative to the body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f32,
    /// Mount offset in the body frame (FLU), metres.
    pub mount: [f32; 3],
    pub pitch_deg: f32,
    pub yaw_deg: f32,
    pub roll_deg: f32,
    /// The square policy frame side (the native frame is scaled by its larger side to fit).
    pub policy_size: u32,
    /// Points nearer than this along the optical axis are not projected.
    pub near: f32,
}

impl Default for CameraModel {
    fn default() -> Self {
        Self {
            width: crate::protocol::CAMERA_WIDTH as u32,
            height: crate::protocol::CAMERA_HEIGHT as u32,
            hfov_deg: crate::protocol::CAMERA_HFOV_DEG,
            mount: [0.0, 0.0, -crate::protocol::CAMERA_MOUNT_BELOW_M],
            pitch_deg: crate::protocol::CAMERA_PITCH_DEG,
            yaw_deg: 0.0,
            roll_deg: 0.0,
            policy_size: crate::protocol::POLICY_FRAME as u32,
            near: 0.05,
        }
    }
}

/// A camera placed in the world for one UAV pose.
#[derive(Clone, Copy, Debug)]
pub struct CameraPose {
    pub origin: Vec3,
    pub rot: Rotation3,
}

impl CameraModel {
    /// Focal length in native pixels (square pixels).
    pub fn focal(&self) -> f32 {
        (self.width as f32 * 0.5) / (self.hfov_deg.to_radians() * 0.5).tan()
    }

    pub fn vfov_deg(&self) -> f32 {
        2.0 * (self.height as f32 * 0.5 / self.focal())
            .atan()
            .to_degrees()
    }

    /// Scale from native pixels to the policy frame (by the larger side).
    pub fn letterbox_scale(&self) -> f32 {
        self.policy_size as f32 / self.width.max(self.height) as f32
    }

    /// The (x, y) offset of the scaled image inside the square policy frame (centred padding).
    pub fn letterbox_offset(&self) -> (f32, f32) {
        let s = self.letterbox_scale();
        let w = (self.width as f32 * s).round();
        let h = (self.height as f32 * s).round();
        (
            ((self.policy_size as f32 - w) * 0.5).floor(),
            ((self.policy_size as f32 - h) * 0.5).floor(),
        )
    }

    /// Size of the image content inside the policy frame (224x168 for the default camera).
    pub fn letterbox_content(&self) -> (u32, u32) {
        let s = self.letterbox_scale();
        (
            (self.width as f32 * s).round() as u32,
            (self.height as f32 * s).round() as u32,
        )
    }

    pub fn pose(&self, uav: &Pose4) -> CameraPose {
        let origin = uav.body_to_world(Vec3::new(self.mount[0], self.mount[1], self.mount[2]));
        let rot = Rotation3::world_to_camera(
            self.roll_deg.to_radians(),
            uav.yaw + self.yaw_deg.to_radians(),
            self.pitch_deg.to_radians(),
        );
        CameraPose { origin, rot }
    }

    /// Projects a camera-frame point to native pixel coordinates; `None` behind the near plane.
    pub fn project_camera(&self, pc: Vec3) -> Option<(f32, f32)> {
        if pc.z <= self.near {
            return None;
        }
        let f = self.focal();
        Some((
            self.width as f32 * 0.5 + f * pc.x / pc.z,
            self.height as f32 * 0.5 + f * pc.y / pc.z,
        ))
    }

    pub fn in_image(&self, px: (f32, f32)) -> bool {
        px.0 >= 0.0 && px.0 <= self.width as f32 && px.1 >= 0.0 && px.1 <= self.height as f32
    }

    /// Native pixel to policy-frame pixel.
    pub fn to_policy(&self, px: (f32, f32)) -> (f32, f32) {
        let s = self.letterbox_scale();
        let (ox, oy) = self.letterbox_offset();
        (px.0 * s + ox, px.1 * s + oy)
    }

    /// A native-pixel box `(x0, y0, x1, y1)` in policy-frame pixels.
    pub fn box_to_policy(&self, b: [f32; 4]) -> [f32; 4] {
        let (x0, y0) = self.to_policy((b[0], b[1]));
        let (x1, y1) = self.to_policy((b[2], b[3]));
        [x0, y0, x1, y1]
    }
}

impl CameraPose {
    pub fn world_to_camera(&self, p: Vec3) -> Vec3 {
        self.rot.apply(p - self.origin)
    }

    pub fn camera_to_world(&self, pc: Vec3) -> Vec3 {
        self.origin + self.rot.apply_inverse(pc)
    }

    /// Batched egocentric transform: world points into the camera frame, in place.
    pub fn world_to_camera_batch(&self, points: &mut [Vec3]) {
        for p in points.iter_mut() {
            *p = self.world_to_camera(*p);
        }
    }
}

/// The target's pose relative to the UAV, `P_t = [dx, dy, dz, dyaw]` in the body frame.
pub fn relative_pose(uav: &Pose4, target: &Pose4) -> [f32; 4] {
    uav.relative(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn compose_relative_round_trip() {
        let a = Pose4::new(3.0, -2.0, 10.0, 0.7);
        for d in [
            [1.0, 2.0, -0.5, 0.3],
            [-4.0, 0.0, 1.0, -3.0],
            [0.0, 0.0, 0.0, 0.0],
        ] {
            let b = a.compose(d);
            let r = a.relative(&b);
            for k in 0..4 {
                let expect = if k == 3 { wrap_angle(d[3]) } else { d[k] };
                assert!(close(r[k], expect, 1e-4), "{r:?} vs {d:?}");
            }
        }
    }

    #[test]
    fn body_frame_axes() {
        let p = Pose4::new(0.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2);
        let b = p.world_to_body(Vec3::new(0.0, 5.0, 1.0));
        assert!(close(b.x, 5.0, 1e-5) && close(b.y, 0.0, 1e-5) && close(b.z, 1.0, 1e-6));
        let w = p.body_to_world(Vec3::new(0.0, 2.0, 0.0));
        assert!(close(w.x, -2.0, 1e-5) && close(w.y, 0.0, 1e-5));
    }

    #[test]
    fn wrap_is_in_range() {
        for k in -50..50 {
            let a = wrap_angle(k as f32 * 0.77);
            assert!(a > -std::f32::consts::PI - 1e-6 && a <= std::f32::consts::PI + 1e-6);
        }
        assert!(close(
            wrap_angle(3.0 * std::f32::consts::PI),
            std::f32::consts::PI,
            1e-5
        ));
    }

    #[test]
    fn intrinsics_match_the_paper() {
        let cam = CameraModel::default();
        assert!(close(cam.focal(), 165.685, 0.01));
        assert_eq!(cam.letterbox_content(), (224, 168));
        assert_eq!(cam.letterbox_offset(), (0.0, 28.0));
        assert!(cam.vfov_deg() > 121.0 && cam.vfov_deg() < 123.0);
    }

    #[test]
    fn point_on_axis_projects_to_centre() {
        let cam = CameraModel::default();
        let uav = Pose4::new(10.0, 20.0, 30.0, 1.2);
        let cp = cam.pose(&uav);
        let axis = cp.camera_to_world(Vec3::new(0.0, 0.0, 12.0));
        let px = cam.project_camera(cp.world_to_camera(axis)).unwrap();
        assert!(close(px.0, 400.0, 1e-2) && close(px.1, 300.0, 1e-2));
        let pp = cam.to_policy(px);
        assert!(close(pp.0, 112.0, 1e-2) && close(pp.1, 112.0, 1e-2));
        // The optical axis points 15 degrees below the horizon.
        let dir = (axis - cp.origin).normalize();
        assert!(close(dir.z.asin().to_degrees(), -15.0, 1e-3));
        // Camera is 0.5 m below the UAV centre.
        assert!(close(cp.origin.z, 29.5, 1e-5));
    }

    #[test]
    fn fov_edges_and_behind() {
        let cam = CameraModel::default();
        let uav = Pose4::new(0.0, 0.0, 10.0, 0.0);
        let cp = cam.pose(&uav);
        // A point behind the camera never projects.
        assert!(cam
            .project_camera(cp.world_to_camera(Vec3::new(-5.0, 0.0, 9.5)))
            .is_none());
        // On the right border: 67.5 deg off the optical axis in the camera's horizontal plane.
        let half = (cam.hfov_deg * 0.5).to_radians();
        let edge = cp.camera_to_world(Vec3::new(half.tan() * 10.0, 0.0, 10.0));
        let px = cam.project_camera(cp.world_to_camera(edge)).unwrap();
        assert!(close(px.0, 800.0, 1e-2));
        assert!(cam.in_image(px));
        let beyond = cp.camera_to_world(Vec3::new(half.tan() * 10.0 + 0.5, 0.0, 10.0));
        assert!(!cam.in_image(cam.project_camera(cp.world_to_camera(beyond)).unwrap()));
        // Left of the UAV (world +y at yaw 0) appears on the left of the image.
        let left = cam
            .project_camera(cp.world_to_camera(Vec3::new(10.0, 3.0, 9.0)))
            .unwrap();
        assert!(left.0 < 400.0);
    }

    #[test]
    fn batched_transform_matches_single() {
        let cam = CameraModel::default();
        let cp = cam.pose(&Pose4::new(1.0, 2.0, 3.0, -0.4));
        let pts = [Vec3::new(5.0, 1.0, 0.0), Vec3::new(-2.0, 7.0, 4.0)];
        let mut batch = pts;
        cp.world_to_camera_batch(&mut batch);
        for (p, b) in pts.iter().zip(batch.iter()) {
            let back = cp.camera_to_world(*b);
            assert!((back - *p).length() < 1e-4);
        }
    }
}
