//! The pursuit controller of the `servo` baseline (ours, not the paper's): it reads one estimate
//! of the target's pose `P_t` in the body frame and flies toward a stand-off point behind and
//! above the target, yawing to face it. No map, no planning, no obstacle avoidance.
//!
//! Fed the true pose it is privileged, like the expert: an upper bound of what perfect
//! perception gives a simple controller. Fed a noisy pose it measures how much perception
//! accuracy tracking needs; fed a learned model's `target_pose` it is a modular policy (the
//! model perceives, the controller acts).

use crate::actors::TargetType;
use crate::protocol::{
    max_distance, CAMERA_MOUNT_BELOW_M, CAMERA_PITCH_DEG, CHUNK_LEN, CONTROL_HZ, TICKS_PER_STEP,
};
use crate::scoring::DistanceCategory;
use crate::world::Chunk;

/// The stand-off range as a share of the category's maximum distance.
pub const STANDOFF_SHARE: f32 = 0.45;
/// The stand-off range's cap for vehicles and pedestrians, metres: nearer than the window's
/// middle, where the target is large enough in the frame to be seen.
pub const STANDOFF_CAP_VEHICLE_M: f32 = 8.0;
pub const STANDOFF_CAP_PEDESTRIAN_M: f32 = 4.0;
/// The share of the range error closed per observation step (0.2 s).
pub const RANGE_GAIN: f32 = 0.5;
/// The control ticks over which the yaw error is closed.
pub const YAW_TICKS: f32 = 5.0;
/// The observation step of a pose estimate, seconds (5 Hz).
pub const ESTIMATE_DT_S: f32 = TICKS_PER_STEP as f32 / CONTROL_HZ;
/// Bound of the relative-velocity feed-forward, m/s.
pub const MAX_FEED_FORWARD_M_S: f32 = 15.0;
/// The scale of each axis of a noisy pose (`servo:noise=SIGMA`, the `servo` collection
/// source), per metre of sigma: x, y and z in metres, the yaw in radians.
pub const NOISE_AXES: [f32; 4] = [1.0, 1.0, 0.3, 0.1];

/// Where the controller holds the target: `range` metres ahead, `height` metres below the UAV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoGoal {
    pub range: f32,
    pub height: f32,
}

impl ServoGoal {
    /// The goal for a target type and the instruction's distance category.
    pub fn of(target: TargetType, distance: DistanceCategory) -> Self {
        let cap = match target {
            TargetType::Vehicle => STANDOFF_CAP_VEHICLE_M,
            TargetType::Pedestrian => STANDOFF_CAP_PEDESTRIAN_M,
        };
        let range = (STANDOFF_SHARE * max_distance(target, distance)).min(cap);
        // Above the target by the camera's pitch over that range, so that it sits on the
        // optical axis, plus the camera's mount below the UAV's centre.
        let height = (-CAMERA_PITCH_DEG).to_radians().tan() * range + CAMERA_MOUNT_BELOW_M;
        Self { range, height }
    }
}

/// The chunk that closes on `goal` from the estimate `pose` (`[dx, dy, dz, dyaw]` of the target
/// in the body frame); `previous`, the estimate one observation step before, feeds the target's
/// horizontal relative velocity forward (its vertical motion is small, and the feed-forward
/// there would add the estimates' noise only). Without a finite estimate it hovers (zeros);
/// a `previous` that is not finite feeds nothing forward.
pub fn servo_chunk(pose: [f32; 4], previous: Option<[f32; 4]>, goal: ServoGoal) -> Chunk {
    let mut chunk = [[0.0; 4]; CHUNK_LEN];
    if !pose.iter().all(|v| v.is_finite()) {
        return chunk;
    }
    let previous = previous.filter(|p| p.iter().all(|v| v.is_finite()));
    let [x, y, z, _] = pose;
    let range = x.hypot(y);
    let bearing = y.atan2(x);
    let velocity = previous.map_or([0.0; 2], |p| {
        [0, 1].map(|k| {
            ((pose[k] - p[k]) / ESTIMATE_DT_S).clamp(-MAX_FEED_FORWARD_M_S, MAX_FEED_FORWARD_M_S)
        })
    });
    let error = [
        (range - goal.range) * bearing.cos(),
        (range - goal.range) * bearing.sin(),
        z + goal.height,
    ];
    for (i, row) in chunk.iter_mut().enumerate() {
        let tick = (i + 1) as f32;
        let closed = (RANGE_GAIN * tick / YAW_TICKS).min(1.0);
        let ahead = tick / CHUNK_LEN as f32;
        for k in 0..3 {
            row[k] = error[k] * closed + velocity.get(k).map_or(0.0, |v| v * ahead);
        }
        row[3] = bearing * (tick / YAW_TICKS).min(1.0);
    }
    chunk
}

/// An estimate carried through a step without a new one: `previous` (body frame at t-1) seen
/// from the body frame at t, after the UAV moved by `state` (`S_t`, the body velocity and yaw
/// rate over that step). The target is taken to stand still: a coasted estimate is a
/// prediction for a few steps, not a track.
pub fn coast(previous: [f32; 4], state: [f32; 4]) -> [f32; 4] {
    let [vx, vy, vz, yaw_rate] = state;
    let turn = yaw_rate * ESTIMATE_DT_S;
    let (s, c) = turn.sin_cos();
    let x = previous[0] - vx * ESTIMATE_DT_S;
    let y = previous[1] - vy * ESTIMATE_DT_S;
    [
        c * x + s * y,
        -s * x + c * y,
        previous[2] - vz * ESTIMATE_DT_S,
        crate::geometry::wrap_angle(previous[3] - turn),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLOSE_VEHICLE: ServoGoal = ServoGoal {
        range: 8.0,
        height: 2.64,
    };

    #[test]
    fn a_goal_holds_the_target_on_the_optical_axis_within_its_window() {
        for t in TargetType::ALL {
            for d in DistanceCategory::ALL {
                let g = ServoGoal::of(t, d);
                assert!(
                    g.range > 0.0 && g.range < max_distance(t, d),
                    "{t:?} {d:?} {g:?}"
                );
                assert!(g.height > CAMERA_MOUNT_BELOW_M);
            }
        }
        let g = ServoGoal::of(TargetType::Vehicle, DistanceCategory::Close);
        assert_eq!(g.range, STANDOFF_CAP_VEHICLE_M);
        assert!((g.height - CLOSE_VEHICLE.height).abs() < 0.01, "{g:?}");
    }

    #[test]
    fn a_target_at_the_goal_gives_a_hover() {
        let pose = [8.0, 0.0, -CLOSE_VEHICLE.height, 0.0];
        let chunk = servo_chunk(pose, Some(pose), CLOSE_VEHICLE);
        assert!(chunk.iter().flatten().all(|v| v.abs() < 1e-5), "{chunk:?}");
    }

    #[test]
    fn it_closes_on_a_far_target_and_turns_toward_one_on_the_left() {
        let far = servo_chunk([20.0, 0.0, -2.64, 0.0], None, CLOSE_VEHICLE);
        assert!(far[0][0] > 0.0 && far[CHUNK_LEN - 1][0] > far[0][0]);
        assert!(
            (far[CHUNK_LEN - 1][0] - 12.0).abs() < 1e-4,
            "{:?}",
            far[CHUNK_LEN - 1]
        );
        let left = servo_chunk([8.0, 8.0, -2.64, 0.0], None, CLOSE_VEHICLE);
        let yaw = left[CHUNK_LEN - 1][3];
        assert!((yaw - std::f32::consts::FRAC_PI_4).abs() < 1e-5, "{yaw}");
        assert!(left[4][1] > 0.0, "it moves left as well");
    }

    #[test]
    fn without_an_estimate_it_hovers() {
        let none = servo_chunk([f32::NAN, 0.0, 0.0, 0.0], None, CLOSE_VEHICLE);
        assert!(none.iter().flatten().all(|v| *v == 0.0));
        let pose = [20.0, 0.0, -2.64, 0.0];
        let stale = servo_chunk(pose, Some([f32::INFINITY; 4]), CLOSE_VEHICLE);
        assert_eq!(stale, servo_chunk(pose, None, CLOSE_VEHICLE));
    }

    #[test]
    fn a_coasted_estimate_follows_the_uavs_own_motion() {
        // Flying forward at 5 m/s for 0.2 s brings a target 10 m ahead to 9 m.
        let ahead = coast([10.0, 0.0, -2.0, 0.0], [5.0, 0.0, 0.0, 0.0]);
        assert!(
            (ahead[0] - 9.0).abs() < 1e-6 && ahead[1].abs() < 1e-6,
            "{ahead:?}"
        );
        // Turning left by 90 degrees puts a target that was ahead on the right.
        let turn = std::f32::consts::FRAC_PI_2 / ESTIMATE_DT_S;
        let right = coast([10.0, 0.0, -2.0, 0.0], [0.0, 0.0, 0.0, turn]);
        assert!(
            right[0].abs() < 1e-4 && (right[1] + 10.0).abs() < 1e-4,
            "{right:?}"
        );
        assert!((right[3] + std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    }

    #[test]
    fn the_targets_motion_is_fed_forward() {
        let now = [8.0, 0.0, -2.64, 0.0];
        let before = [7.0, 0.0, -2.64, 0.0];
        let chunk = servo_chunk(now, Some(before), CLOSE_VEHICLE);
        // 1 m in 0.2 s: 5 m/s, flown for the chunk's 1 s.
        assert!(
            (chunk[CHUNK_LEN - 1][0] - 5.0).abs() < 1e-4,
            "{:?}",
            chunk[CHUNK_LEN - 1]
        );
        let jump = servo_chunk(now, Some([-100.0, 0.0, 0.0, 0.0]), CLOSE_VEHICLE);
        assert!(jump[CHUNK_LEN - 1][0] <= MAX_FEED_FORWARD_M_S + 1e-4);
    }
}
