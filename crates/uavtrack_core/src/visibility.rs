//! Is the target in the camera's field of view, and how much of it is not occluded?
//!
//! Nine sample points of the target's box (its centre and its corners pulled 10% inwards) are
//! projected into the camera; each one inside the image is tested by a parry ray cast from the
//! camera against the static scene and against every other actor's box.

use crate::actors::Actor;
use crate::geometry::{CameraModel, CameraPose, Pose4, Vec3};
use crate::protocol::FovRule;
use crate::scene::StaticScene;
use rapier3d::math::{Pose, Rot3};
use rapier3d::parry::query::{Ray, RayCast};
use rapier3d::parry::shape::Cuboid;
use serde::Serialize;

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Visibility {
    /// The target's centre is in front of the camera and inside the image.
    pub in_fov: bool,
    /// All eight corners of the target's box are in front of the camera and inside the image.
    pub box_in_fov: bool,
    /// Fraction of sample points inside the image.
    pub fov_fraction: f32,
    /// Fraction of sample points inside the image and not occluded.
    pub visible_fraction: f32,
    /// Projected bounding box in native pixels (x0, y0, x1, y1), clipped to the image.
    pub bbox: Option<[f32; 4]>,
}

impl Visibility {
    /// Whether the target counts as in the field of view under `rule`.
    pub fn in_view(&self, rule: FovRule) -> bool {
        match rule {
            FovRule::Centre => self.in_fov,
            FovRule::Box => self.box_in_fov,
        }
    }
}

/// Whether the segment from `origin` to `origin + dir` passes through another actor's box.
pub fn actor_blocks(actor: &Actor, origin: Vec3, dir: Vec3) -> bool {
    // Cheap sphere test before the exact box ray cast.
    let to_c = actor.pose.position() - origin;
    let len2 = dir.length_squared().max(1e-9);
    let t = (to_c.dot(dir) / len2).clamp(0.0, 1.0);
    let radius = actor.half.length();
    if (to_c - dir * t).length_squared() > radius * radius {
        return false;
    }
    let shape = Cuboid::new(actor.half);
    let pose = Pose::from_parts(actor.pose.position(), Rot3::from_rotation_z(actor.pose.yaw));
    shape.intersects_ray(&pose, &Ray::new(origin, dir), 1.0)
}

pub fn target_visibility(
    camera: &CameraModel,
    uav: &Pose4,
    scene: &StaticScene,
    actors: &[Actor],
    target: usize,
) -> Visibility {
    let cam = camera.pose(uav);
    let t = &actors[target];
    let points = t.sample_points(0.9);
    let mut in_image = 0usize;
    let mut visible = 0usize;
    let mut centre_in = false;
    for (k, p) in points.iter().enumerate() {
        let Some(px) = camera.project_camera(cam.world_to_camera(*p)) else {
            continue;
        };
        if !camera.in_image(px) {
            continue;
        }
        in_image += 1;
        if k == 0 {
            centre_in = true;
        }
        // Stop just short of the point so the target's own surface never counts.
        let dir = (*p - cam.origin) * 0.995;
        if scene.cast_ray(cam.origin, dir, 1.0).is_some() {
            continue;
        }
        if actors
            .iter()
            .enumerate()
            .any(|(j, a)| j != target && actor_blocks(a, cam.origin, dir))
        {
            continue;
        }
        visible += 1;
    }
    let n = points.len() as f32;
    let (bbox, box_in_fov) = box_projection(camera, &cam, t);
    Visibility {
        in_fov: centre_in,
        box_in_fov,
        fov_fraction: in_image as f32 / n,
        visible_fraction: visible as f32 / n,
        bbox,
    }
}

/// The 2-D box around the projections of the target's 8 corners (those in front of the camera).
pub fn projected_bbox(camera: &CameraModel, uav: &Pose4, actor: &Actor) -> Option<[f32; 4]> {
    box_projection(camera, &camera.pose(uav), actor).0
}

/// One pass over the 8 corners of `actor`'s box: the clipped 2-D box around those in front of
/// the camera, and whether all 8 are in front and inside the image.
fn box_projection(
    camera: &CameraModel,
    cam: &CameraPose,
    actor: &Actor,
) -> (Option<[f32; 4]>, bool) {
    let mut bb = [
        f32::INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NEG_INFINITY,
    ];
    let mut any = false;
    let mut all_inside = true;
    for p in actor.sample_points(1.0).iter().skip(1) {
        match camera.project_camera(cam.world_to_camera(*p)) {
            Some(px) => {
                any = true;
                all_inside &= camera.in_image(px);
                bb = [
                    bb[0].min(px.0),
                    bb[1].min(px.1),
                    bb[2].max(px.0),
                    bb[3].max(px.1),
                ];
            }
            None => all_inside = false,
        }
    }
    if !any {
        return (None, false);
    }
    let (w, h) = (camera.width as f32, camera.height as f32);
    let clipped = [
        bb[0].clamp(0.0, w),
        bb[1].clamp(0.0, h),
        bb[2].clamp(0.0, w),
        bb[3].clamp(0.0, h),
    ];
    let bbox = (clipped[2] > clipped[0] && clipped[3] > clipped[1]).then_some(clipped);
    (bbox, all_inside)
}
