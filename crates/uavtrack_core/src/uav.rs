//! The UAV: a kinematic 4-DoF body (x, y, z, yaw) that executes action chunks within the
//! paper's per-tick limits and cannot pass through the ground, buildings, obstacles or actors.

use crate::actors::Actor;
use crate::geometry::{wrap_angle, Pose4, Vec3};
use crate::protocol::{
    MAX_HORIZONTAL_STEP_M, MAX_VERTICAL_STEP_M, MAX_YAW_STEP_DEG, MIN_ALTITUDE_M, UAV_RADIUS_M,
};
use crate::scene::{StaticKind, StaticScene};
use rapier3d::math::{Pose, Rot3};
use rapier3d::parry::query::{cast_shapes, ShapeCastOptions};
use rapier3d::parry::shape::{Ball, Cuboid};
use serde::{Deserialize, Serialize};

/// Per-tick motion limits (the paper's control granularity) and the body's size.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct UavLimits {
    pub max_horizontal: f32,
    pub max_vertical: f32,
    pub max_yaw_deg: f32,
    /// The flight controller never descends below this altitude of the UAV centre.
    pub min_altitude: f32,
    /// Radius of the collision ball.
    pub radius: f32,
}

impl Default for UavLimits {
    fn default() -> Self {
        Self {
            max_horizontal: MAX_HORIZONTAL_STEP_M,
            max_vertical: MAX_VERTICAL_STEP_M,
            max_yaw_deg: MAX_YAW_STEP_DEG,
            min_altitude: MIN_ALTITUDE_M,
            radius: UAV_RADIUS_M,
        }
    }
}

impl UavLimits {
    /// Clamps a world-frame step (dx, dy, dz, dyaw) to the limits.
    pub fn clamp_step(&self, d: [f32; 4]) -> [f32; 4] {
        let h = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let k = if h > self.max_horizontal {
            self.max_horizontal / h
        } else {
            1.0
        };
        let yaw = self.max_yaw_deg.to_radians();
        [
            d[0] * k,
            d[1] * k,
            d[2].clamp(-self.max_vertical, self.max_vertical),
            d[3].clamp(-yaw, yaw),
        ]
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CollisionKind {
    Ground,
    Building,
    Obstacle,
    Vehicle,
    Pedestrian,
}

impl CollisionKind {
    fn from_static(k: StaticKind) -> Self {
        match k {
            StaticKind::Ground => Self::Ground,
            StaticKind::Building => Self::Building,
            StaticKind::Pole | StaticKind::Tree => Self::Obstacle,
        }
    }
}

fn actor_kind(a: &Actor) -> CollisionKind {
    if a.is_vehicle() {
        CollisionKind::Vehicle
    } else {
        CollisionKind::Pedestrian
    }
}

#[derive(Clone, Debug)]
pub struct Uav {
    pub pose: Pose4,
    /// `[vx, vy, vz, yaw_rate]` in the body frame over the last tick.
    pub state: [f32; 4],
    pub collision: Option<CollisionKind>,
}

impl Uav {
    pub fn new(pose: Pose4) -> Self {
        Self {
            pose,
            state: [0.0; 4],
            collision: None,
        }
    }

    /// Moves the UAV out of every actor box it is inside (grown by `radius`): an actor that drove
    /// into it pushes it aside, by the shortest way that leaves the static scene clear.
    pub fn push_out_of_actors(&mut self, actors: &[Actor], radius: f32, scene: &StaticScene) {
        for a in actors {
            if a.contains(self.pose.position(), radius) {
                let p = a.push_out(self.pose.position(), radius + 0.05, |q| {
                    !scene.ball_overlaps(q, radius)
                });
                self.pose = Pose4::new(p.x, p.y, p.z, self.pose.yaw);
            }
        }
    }

    /// An actor that moved into the UAV this tick.
    pub fn hit_by_actor(&self, actors: &[Actor], radius: f32) -> Option<CollisionKind> {
        let p = self.pose.position();
        actors
            .iter()
            .find(|a| a.contains(p, radius))
            .map(actor_kind)
    }

    /// Moves one control tick toward `desired`, clamped to the limits; stops at first contact.
    pub fn tick(
        &mut self,
        desired: &Pose4,
        limits: &UavLimits,
        scene: &StaticScene,
        actors: &[Actor],
        dt: f32,
    ) {
        let before = self.pose;
        let mut d = limits.clamp_step([
            desired.x - self.pose.x,
            desired.y - self.pose.y,
            desired.z - self.pose.z,
            wrap_angle(desired.yaw - self.pose.yaw),
        ]);
        // The controller holds the minimum altitude: it never commands a descent below it.
        if self.pose.z + d[2] < limits.min_altitude {
            d[2] = (limits.min_altitude - self.pose.z).min(limits.max_vertical);
        }
        let motion = Vec3::new(d[0], d[1], d[2]);
        let mut toi = 1.0f32;
        let mut hit = None;
        if motion.length_squared() > 0.0 {
            // Touching a surface is not a collision; moving into it is.
            if let Some(h) = scene.cast_ball_separating(self.pose.position(), limits.radius, motion)
            {
                if h.toi < toi {
                    toi = h.toi;
                    hit = Some(CollisionKind::from_static(h.kind));
                }
            }
            if let Some((t, kind)) =
                cast_against_actors(self.pose.position(), motion, limits.radius, actors)
            {
                if t < toi {
                    toi = t;
                    hit = Some(kind);
                }
            }
        }
        let moved = motion * toi;
        self.pose = Pose4::new(
            self.pose.x + moved.x,
            self.pose.y + moved.y,
            self.pose.z + moved.z,
            wrap_angle(self.pose.yaw + d[3]),
        );
        if hit.is_some() {
            self.collision = hit;
        }
        self.state = body_velocity(&before, &self.pose, dt);
    }
}

/// `[vx, vy, vz, yaw_rate]` of the motion from `from` to `to` over `seconds`, in the body
/// frame of `to`: over one tick, or the mean over a control step.
pub fn body_velocity(from: &Pose4, to: &Pose4, seconds: f32) -> [f32; 4] {
    let v = (to.position() - from.position()) / seconds;
    let (s, c) = to.yaw.sin_cos();
    [
        c * v.x + s * v.y,
        -s * v.x + c * v.y,
        v.z,
        wrap_angle(to.yaw - from.yaw) / seconds,
    ]
}

/// Sweeps the UAV's ball from `pos` by `motion` against every actor's box (a sphere pre-test
/// skips the far ones); the first contact as a fraction of `motion` and what was hit.
pub fn cast_against_actors(
    pos: Vec3,
    motion: Vec3,
    radius: f32,
    actors: &[Actor],
) -> Option<(f32, CollisionKind)> {
    let ball = Ball::new(radius);
    let reach = motion.length() + radius;
    let opts = ShapeCastOptions {
        max_time_of_impact: 1.0,
        stop_at_penetration: true,
        ..Default::default()
    };
    let ball_pose = Pose::from_translation(pos);
    let mut best: Option<(f32, CollisionKind)> = None;
    for a in actors {
        if (a.pose.position() - pos).length() > a.half.length() + reach {
            continue;
        }
        let cuboid = Cuboid::new(a.half);
        let pose = Pose::from_parts(a.pose.position(), Rot3::from_rotation_z(a.pose.yaw));
        if let Ok(Some(hit)) =
            cast_shapes(&ball_pose, motion, &ball, &pose, Vec3::ZERO, &cuboid, opts)
        {
            if best.is_none_or(|b| hit.time_of_impact < b.0) {
                best = Some((hit.time_of_impact, actor_kind(a)));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::Building;

    fn wall() -> StaticScene {
        let b = Building {
            center: [10.0, 0.0, 10.0],
            half: [1.0, 20.0, 10.0],
            color: [0; 3],
        };
        StaticScene::build(&[b], &[], [-50.0, -50.0, 50.0, 50.0])
    }

    #[test]
    fn limits_clamp_each_tick() {
        let scene = wall();
        let limits = UavLimits::default();
        let mut uav = Uav::new(Pose4::new(0.0, 0.0, 5.0, 0.0));
        uav.tick(&Pose4::new(0.0, -5.0, 8.0, 1.0), &limits, &scene, &[], 0.04);
        assert!((uav.pose.y + 1.35).abs() < 1e-5);
        assert!((uav.pose.z - 5.35).abs() < 1e-5);
        assert!((uav.pose.yaw - 3.5f32.to_radians()).abs() < 1e-6);
        assert!(uav.collision.is_none());
        // Body-frame velocity: moving to the world's -y while facing +x is moving right.
        assert!(uav.state[1] < -30.0 && uav.state[3] > 0.0);
    }

    #[test]
    fn cannot_fly_through_a_building() {
        let scene = wall();
        let limits = UavLimits::default();
        let mut uav = Uav::new(Pose4::new(7.0, 0.0, 5.0, 0.0));
        for _ in 0..10 {
            uav.tick(&Pose4::new(20.0, 0.0, 5.0, 0.0), &limits, &scene, &[], 0.04);
        }
        assert!(uav.pose.x <= 9.0 - limits.radius + 1e-3, "{}", uav.pose.x);
        assert_eq!(uav.collision, Some(CollisionKind::Building));
    }

    #[test]
    fn holds_minimum_altitude() {
        let scene = wall();
        let limits = UavLimits::default();
        let mut uav = Uav::new(Pose4::new(0.0, 0.0, 1.0, 0.0));
        for _ in 0..5 {
            uav.tick(&Pose4::new(0.0, 0.0, -3.0, 0.0), &limits, &scene, &[], 0.04);
        }
        assert!((uav.pose.z - limits.min_altitude).abs() < 1e-5);
        assert!(uav.collision.is_none());
    }
}
