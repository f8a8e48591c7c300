//! Visibility against hand-made scenes: FOV, occlusion by a building and by another actor.

use uavtrack_core::actors::{
    sample_pedestrian_attributes, sample_vehicle_attributes, Actor, Attributes, Motion,
};
use uavtrack_core::geometry::{CameraModel, Pose4, Vec3};
use uavtrack_core::rng::Rng;
use uavtrack_core::scene::StaticScene;
use uavtrack_core::town::Building;
use uavtrack_core::visibility::target_visibility;

/// A parked actor of `attrs`'s kind with box half extents `half`, standing on the ground.
fn parked(attrs: Attributes, x: f32, y: f32, half: Vec3) -> Actor {
    Actor {
        attrs,
        pose: Pose4::new(x, y, half.z, 0.0),
        velocity: Vec3::ZERO,
        half,
        motion: Motion::Parked,
    }
}

fn car_at(x: f32, y: f32) -> Actor {
    let attrs = sample_vehicle_attributes(&mut Rng::new(1));
    parked(attrs, x, y, Vec3::new(2.3, 0.9, 0.75))
}

fn walker_at(x: f32, y: f32) -> Actor {
    let attrs = sample_pedestrian_attributes(&mut Rng::new(2));
    parked(attrs, x, y, Vec3::new(0.2, 0.3, 0.85))
}

#[test]
fn target_behind_a_building_is_occluded_then_visible_again() {
    // A tall building 20 m ahead of the UAV, between x = 18 and 22, spanning y in [-5, 5].
    let b = Building {
        center: [20.0, 0.0, 15.0],
        half: [2.0, 5.0, 15.0],
        color: [0; 3],
    };
    let scene = StaticScene::build(&[b], &[], [-100.0, -100.0, 100.0, 100.0]);
    let cam = CameraModel::default();
    let uav = Pose4::new(0.0, 0.0, 3.0, 0.0);
    let mut seen = Vec::new();
    // The car drives from behind the building (y = 0) out to the side (y = 14).
    for k in 0..8 {
        let y = k as f32 * 2.0;
        let actors = vec![car_at(30.0, y)];
        let v = target_visibility(&cam, &uav, &scene, &actors, 0);
        seen.push((y, v.in_fov, v.visible_fraction));
    }
    assert!(seen[0].1, "in the FOV even when hidden");
    assert_eq!(
        seen[0].2, 0.0,
        "fully occluded behind the building: {seen:?}"
    );
    let last = seen.last().unwrap();
    assert!(last.2 > 0.9, "visible again once out: {seen:?}");
    // Partial visibility on the way out, monotone in between.
    assert!(seen.windows(2).all(|w| w[1].2 >= w[0].2), "{seen:?}");
    assert!(seen.iter().any(|s| s.2 > 0.0 && s.2 < 1.0), "{seen:?}");
}

#[test]
fn another_actor_can_occlude_the_target() {
    let scene = StaticScene::build(&[], &[], [-100.0, -100.0, 100.0, 100.0]);
    let cam = CameraModel::default();
    // A low UAV looking at a pedestrian with a car right in front of it.
    let uav = Pose4::new(0.0, 0.0, 1.0, 0.0);
    let clear = vec![walker_at(10.0, 0.0)];
    let v = target_visibility(&cam, &uav, &scene, &clear, 0);
    assert!(v.in_fov && v.visible_fraction > 0.99);
    let mut blocked = clear.clone();
    let mut van = car_at(5.0, 0.0);
    van.half = Vec3::new(1.0, 3.0, 1.5);
    van.pose.z = 1.5;
    blocked.push(van);
    let v = target_visibility(&cam, &uav, &scene, &blocked, 0);
    assert!(v.visible_fraction < 0.2, "{v:?}");
}

#[test]
fn fov_edge_cases() {
    let scene = StaticScene::build(&[], &[], [-100.0, -100.0, 100.0, 100.0]);
    let cam = CameraModel::default();
    let uav = Pose4::new(0.0, 0.0, 5.0, 0.0);
    // Behind the camera.
    let behind = vec![car_at(-10.0, 0.0)];
    let v = target_visibility(&cam, &uav, &scene, &behind, 0);
    assert!(!v.in_fov && v.visible_fraction == 0.0 && v.bbox.is_none());
    // 60 deg to the side is inside the 135 deg FOV, 80 deg is not.
    let inside = vec![car_at(
        10.0 * 60f32.to_radians().cos(),
        10.0 * 60f32.to_radians().sin(),
    )];
    assert!(target_visibility(&cam, &uav, &scene, &inside, 0).in_fov);
    let outside = vec![car_at(
        20.0 * 80f32.to_radians().cos(),
        20.0 * 80f32.to_radians().sin(),
    )];
    assert!(!target_visibility(&cam, &uav, &scene, &outside, 0).in_fov);
    // Straight ahead: the box projects around the image centre column.
    let ahead = vec![car_at(15.0, 0.0)];
    let v = target_visibility(&cam, &uav, &scene, &ahead, 0);
    let bb = v.bbox.unwrap();
    assert!(bb[0] < 400.0 && bb[2] > 400.0, "{bb:?}");
}
