//! The scoring rules through the World: hand-made scenes (flat ground, a wall, parked actors,
//! the UAV hovering at a fixed pose), each scored by `World::step` exactly as an episode is.
//!
//! Hover chunks are zeros: every tick's desired pose is the step's starting pose, so the UAV
//! holds the pose a test gives it (above the protocol's altitude floor).

use std::sync::Arc;
use uavtrack_core::actors::{
    ActorKind, Actors, AgeBracket, Attributes, Gender, Motion, TargetType,
};
use uavtrack_core::geometry::{CameraModel, Pose4, Vec3};
use uavtrack_core::protocol::{
    max_distance, CollisionRule, DistanceFloors, FovRule, Protocol, PEDESTRIAN_MAX_DISTANCE_M,
    VEHICLE_MAX_DISTANCE_M,
};
use uavtrack_core::render::{solo_coverage, Frame, RenderOptions};
use uavtrack_core::rng::Rng;
use uavtrack_core::scoring::{DistanceCategory, Termination};
use uavtrack_core::town::{Building, RoadSource, Town};
use uavtrack_core::uav::CollisionKind;
use uavtrack_core::world::{Chunk, StepOutput, World, WorldConfig, CHUNK_LEN};

const HOVER: Chunk = [[0.0; 4]; CHUNK_LEN];
/// Flat ground well beyond every scene below.
const BOUNDS: [f32; 4] = [-200.0, -200.0, 200.0, 200.0];
/// How far above the target's centre the UAV hovers in the distance tests, metres.
const ABOVE: f32 = 2.0;

fn car() -> Attributes {
    Attributes {
        kind: ActorKind::Car,
        color: [200, 30, 30],
        secondary: [30, 30, 35],
        age: None,
        gender: None,
        size: [4.6, 1.8, 1.45],
        model: "sedan".into(),
    }
}

fn walker() -> Attributes {
    Attributes {
        kind: ActorKind::Pedestrian,
        color: [40, 70, 160],
        secondary: [30, 30, 35],
        age: Some(AgeBracket::Adult),
        gender: Some(Gender::Male),
        size: [0.45, 0.6, 1.75],
        model: "walker".into(),
    }
}

/// A bus-sized box standing broadside: 12 m wide across the view, 3.5 m tall.
fn bus_broadside() -> Attributes {
    Attributes {
        size: [2.5, 12.0, 3.5],
        model: "bus".into(),
        ..car()
    }
}

fn of_type(t: TargetType) -> Attributes {
    match t {
        TargetType::Vehicle => car(),
        TargetType::Pedestrian => walker(),
    }
}

/// The pose that stands an actor of `attrs` on the ground at (x, y).
fn on_ground(attrs: &Attributes, x: f32, y: f32, yaw: f32) -> Pose4 {
    Pose4::new(x, y, attrs.size[2] * 0.5, yaw)
}

fn wall(center: [f32; 3], half: [f32; 3]) -> Building {
    Building {
        center,
        half,
        color: [128, 128, 128],
    }
}

fn config(images: bool) -> WorldConfig {
    WorldConfig {
        images,
        ..WorldConfig::default()
    }
}

fn world(
    buildings: Vec<Building>,
    actors: Actors,
    target: usize,
    uav: Pose4,
    distance: DistanceCategory,
    protocol: Protocol,
    images: bool,
) -> World {
    let town = Arc::new(Town::hand_made(buildings, BOUNDS));
    World::from_scene(
        town,
        actors,
        target,
        uav,
        distance,
        protocol,
        config(images),
    )
    .unwrap()
}

/// One hover step; the UAV must not have moved.
fn hover(w: &mut World) -> StepOutput {
    let before = w.uav.pose;
    let out = w.step(&HOVER).unwrap();
    assert_eq!(out.uav, before, "a hover step holds the pose");
    out
}

/// A world with only the target, `d` metres (3-D, centre to centre) straight ahead of a UAV
/// hovering `ABOVE` metres above the target's centre and facing it.
fn target_at_distance(
    t: TargetType,
    d: f32,
    distance: DistanceCategory,
    protocol: Protocol,
) -> World {
    let attrs = of_type(t);
    let x = (d * d - ABOVE * ABOVE).sqrt();
    let mut actors = Actors::default();
    let pose = on_ground(&attrs, x, 0.0, 0.0);
    let target = actors.park(attrs, pose);
    let uav = Pose4::new(0.0, 0.0, pose.z + ABOVE, 0.0);
    world(Vec::new(), actors, target, uav, distance, protocol, false)
}

fn strict() -> Protocol {
    Protocol::preset("strict").unwrap()
}

const TYPES: [TargetType; 2] = [TargetType::Vehicle, TargetType::Pedestrian];

#[test]
fn the_distance_bounds_are_the_papers() {
    assert_eq!(VEHICLE_MAX_DISTANCE_M, [25.0, 35.0, 40.0]);
    assert_eq!(PEDESTRIAN_MAX_DISTANCE_M, [10.0, 15.0, 20.0]);
    use DistanceCategory::*;
    for (t, want) in [
        (TargetType::Vehicle, [25.0, 35.0, 40.0]),
        (TargetType::Pedestrian, [10.0, 15.0, 20.0]),
    ] {
        let got = [Close, Suitable, Far].map(|d| max_distance(t, d));
        assert_eq!(got, want, "{t:?}");
    }
}

/// Each category's upper bound: in view and unoccluded, 0.2 m inside is tracked and 0.2 m
/// outside is not, for the range alone; under both presets (nested and banded floors, centre
/// and box rules).
#[test]
fn each_category_tracks_inside_its_bound_and_not_beyond() {
    for protocol in [Protocol::default(), strict()] {
        for t in TYPES {
            for d in DistanceCategory::ALL {
                let d_max = max_distance(t, d);
                let label = format!("{} {t:?} {d:?} d_max {d_max}", protocol.label());

                let mut w = target_at_distance(t, d_max - 0.2, d, protocol);
                let s = hover(&mut w).score;
                assert!((s.distance - (d_max - 0.2)).abs() < 1e-3, "{label}: {s:?}");
                assert!(s.in_range && s.tracked, "{label}, 0.2 m inside: {s:?}");
                assert_eq!(w.scorer.tracked_steps, 1, "{label}");

                let mut w = target_at_distance(t, d_max + 0.2, d, protocol);
                let s = hover(&mut w).score;
                assert!((s.distance - (d_max + 0.2)).abs() < 1e-3, "{label}: {s:?}");
                assert!(s.in_fov && s.visible_fraction == 1.0, "{label}: {s:?}");
                assert!(!s.in_range && !s.tracked, "{label}, 0.2 m outside: {s:?}");
                assert_eq!((w.scorer.tracked_steps, s.consecutive_misses), (0, 1));
            }
        }
    }
}

/// The floors: banded windows (the strict preset's) reject a target closer than the category's
/// `d_min` and track it 0.2 m beyond; nested ones (the default) track both. The close band's
/// floor is 0, so a close target a few metres away is tracked under either.
#[test]
fn d_min_rejects_closer_targets_only_with_banded_floors() {
    assert_eq!(strict().d_min, DistanceFloors::BANDED);
    assert_eq!(Protocol::default().d_min, DistanceFloors::NESTED);
    let banded = Protocol {
        d_min: DistanceFloors::BANDED,
        ..Protocol::default()
    };
    for t in TYPES {
        for d in [DistanceCategory::Suitable, DistanceCategory::Far] {
            let floor = DistanceFloors::BANDED.get(t, d);
            assert!(floor > 0.0, "{t:?} {d:?}");
            let label = format!("{t:?} {d:?} d_min {floor}");
            for (protocol, closer_tracked) in [(banded, false), (Protocol::default(), true)] {
                let mut w = target_at_distance(t, floor - 0.2, d, protocol);
                let s = hover(&mut w).score;
                assert!(s.in_fov && s.visible_fraction == 1.0, "{label}: {s:?}");
                assert_eq!(s.in_range, closer_tracked, "{label} 0.2 m closer: {s:?}");
                assert_eq!(s.tracked, closer_tracked, "{label} 0.2 m closer: {s:?}");

                let mut w = target_at_distance(t, floor + 0.2, d, protocol);
                let s = hover(&mut w).score;
                assert!(s.in_range && s.tracked, "{label} 0.2 m beyond: {s:?}");
            }
        }
        let mut w = target_at_distance(t, 4.0, DistanceCategory::Close, banded);
        let s = hover(&mut w).score;
        assert!(s.tracked, "{t:?} close at 4 m, banded: {s:?}");
    }
}

/// The ground point where the centre of an actor of half height `half_z` projects to native
/// pixel (u, v) of the UAV's camera.
fn ground_point_at_pixel(uav: &Pose4, u: f32, v: f32, half_z: f32) -> (f32, f32) {
    let cam = CameraModel::default();
    let cp = cam.pose(uav);
    let f = cam.focal();
    let ray = cp.rot.apply_inverse(Vec3::new(
        (u - cam.width as f32 * 0.5) / f,
        (v - cam.height as f32 * 0.5) / f,
        1.0,
    ));
    assert!(ray.z < 0.0, "pixel ({u}, {v}) looks above the horizon");
    let p = cp.origin + ray * ((half_z - cp.origin.z) / ray.z);
    (p.x, p.y)
}

/// Centre rule against box rule: a car whose centre projects 10 px inside the right edge
/// (its box reaching beyond it) is tracked under `Centre` only; one at the image centre under
/// both; one whose centre is 15 px beyond the edge, or one behind the camera, under neither.
#[test]
fn the_fov_rules_decide_a_target_at_the_image_edge() {
    let uav = Pose4::new(0.0, 0.0, 4.0, 0.0);
    let attrs = car();
    let half_z = attrs.size[2] * 0.5;
    let place = |u: f32| ground_point_at_pixel(&uav, u, 350.0, half_z);
    // (where, centre in image, whole box in image)
    let cases = [
        ("centre", place(400.0), true, true),
        ("edge", place(790.0), true, false),
        ("beyond", place(815.0), false, false),
        ("behind", (-8.0, 0.0), false, false),
    ];
    for (name, (x, y), centre_in, box_in) in cases {
        for rule in [FovRule::Centre, FovRule::Box] {
            let protocol = Protocol {
                fov: rule,
                ..Protocol::default()
            };
            let mut actors = Actors::default();
            let target = actors.park(attrs.clone(), on_ground(&attrs, x, y, 0.0));
            let mut w = world(
                Vec::new(),
                actors,
                target,
                uav,
                DistanceCategory::Far,
                protocol,
                false,
            );
            let out = hover(&mut w);
            let (v, s) = (out.visibility, out.score);
            let label = format!("{name} at ({x:.2}, {y:.2}) under {rule:?}: {v:?} {s:?}");
            assert_eq!((v.in_fov, v.box_in_fov), (centre_in, box_in), "{label}");
            assert!(s.in_range, "{label}");
            let in_view = match rule {
                FovRule::Centre => centre_in,
                FovRule::Box => box_in,
            };
            assert_eq!(s.in_fov, in_view, "{label}");
            assert_eq!(s.tracked, in_view, "{label}");
            if name == "edge" || name == "beyond" {
                // Part of it is in view and unoccluded: only the rule decides.
                assert!(v.visible_fraction > 0.0, "{label}");
            }
        }
    }
}

/// A UAV low behind a bus-sized box that stands broadside between it and a pedestrian.
#[test]
fn another_actor_hides_the_target_until_it_moves_aside() {
    let uav = Pose4::new(0.0, 0.0, 1.5, 0.0);
    let mut actors = Actors::default();
    let person = walker();
    let target = actors.park(person.clone(), on_ground(&person, 12.0, 0.0, 0.0));
    let bus = bus_broadside();
    let bus_pose = on_ground(&bus, 6.0, 0.0, 0.0);
    let occluder = actors.park(bus.clone(), bus_pose);
    let mut w = world(
        Vec::new(),
        actors,
        target,
        uav,
        DistanceCategory::Far,
        Protocol::default(),
        false,
    );
    let s = hover(&mut w).score;
    assert!(s.in_fov && s.in_range, "{s:?}");
    assert_eq!(s.visible_fraction, 0.0, "behind the bus: {s:?}");
    assert!(!s.tracked);
    w.actors.set_pose(occluder, on_ground(&bus, 6.0, 20.0, 0.0));
    let s = hover(&mut w).score;
    assert_eq!(s.visible_fraction, 1.0, "the bus moved aside: {s:?}");
    assert!(s.tracked && s.consecutive_misses == 0, "{s:?}");
    w.actors.set_pose(occluder, bus_pose);
    let s = hover(&mut w).score;
    assert!(
        !s.tracked && s.consecutive_misses == 1,
        "back in the way: {s:?}"
    );
    assert_eq!((w.scorer.steps, w.scorer.tracked_steps), (3, 1));
}

/// The same through the static scene: a wall between the UAV and the target, or beside it.
#[test]
fn a_wall_hides_the_target() {
    let uav = Pose4::new(0.0, 0.0, 1.5, 0.0);
    for (wall_y, hidden) in [(0.0, true), (20.0, false)] {
        let mut actors = Actors::default();
        let person = walker();
        let target = actors.park(person.clone(), on_ground(&person, 12.0, 0.0, 0.0));
        let buildings = vec![wall([6.0, wall_y, 3.0], [0.5, 8.0, 3.0])];
        let mut w = world(
            buildings,
            actors,
            target,
            uav,
            DistanceCategory::Far,
            Protocol::default(),
            false,
        );
        let s = hover(&mut w).score;
        assert!(s.in_fov && s.in_range, "{s:?}");
        assert_eq!(s.tracked, !hidden, "wall at y = {wall_y}: {s:?}");
        let want = if hidden { 0.0 } else { 1.0 };
        assert_eq!(s.visible_fraction, want, "wall at y = {wall_y}: {s:?}");
    }
}

/// A car of a real town, spawned on its lane with nothing ahead of it for 30 m and 25 m of lane
/// left: (town, actors, its index, the UAV's hover pose 8 m ahead of it on its lane, facing it).
fn car_heading_for_a_hovering_uav() -> (Arc<Town>, Actors, usize, Pose4) {
    let town = Town::get("Town05", RoadSource::Procedural).unwrap();
    for seed in 0..20 {
        let actors = Actors::spawn(&town, &mut Rng::new(seed));
        for (i, a) in actors.list.iter().enumerate() {
            let Motion::Vehicle(v) = &a.motion else {
                continue;
            };
            if a.attrs.kind != ActorKind::Car
                || v.speed < 5.0
                || town.edge_length(v.edge) - v.s < 25.0
            {
                continue;
            }
            let dir = town.lane_edges[v.edge].dir;
            let clear = actors.list.iter().enumerate().all(|(j, o)| {
                let d = o.pose.position() - a.pose.position();
                let ahead = dir[0] * d.x + dir[1] * d.y;
                let side = -dir[1] * d.x + dir[0] * d.y;
                j == i || !(ahead > -1.0 && ahead < 30.0 && side.abs() < 5.0)
            });
            if !clear {
                continue;
            }
            let p = town.lane_point(v.edge, v.lane, v.s + 8.0);
            let yaw = (-dir[1]).atan2(-dir[0]);
            return (town.clone(), actors, i, Pose4::new(p.x, p.y, 1.0, yaw));
        }
    }
    panic!("no free car in 20 spawns");
}

/// A car of the real motion model drives down its lane into the hovering UAV. Under `Fail` the
/// episode ends there as a collision; under `Untracked` the step is untracked and counted,
/// the UAV is pushed out of the car's box, and the episode goes on.
#[test]
fn a_car_driving_into_the_uav() {
    let (town, actors, car, uav) = car_heading_for_a_hovering_uav();
    let radius = WorldConfig::default().limits.radius;
    let mut contact_at = None;
    for rule in [CollisionRule::Fail, CollisionRule::Untracked] {
        let protocol = Protocol {
            collisions: rule,
            ..Protocol::default()
        };
        let mut w = World::from_scene(
            town.clone(),
            actors.clone(),
            car,
            uav,
            DistanceCategory::Close,
            protocol,
            WorldConfig::default(),
        )
        .unwrap();
        let mut out = w.last().to_owned();
        for _ in 0..10 {
            let before = w.uav.pose;
            out = w.step(&HOVER).unwrap();
            if out.collision.is_some() {
                break;
            }
            assert_eq!(out.uav, before, "{rule:?}: the UAV hovers until it is hit");
            assert!(
                out.score.tracked,
                "{rule:?}: the approaching car is tracked"
            );
        }
        assert_eq!(out.collision, Some(CollisionKind::Vehicle), "{rule:?}");
        assert!(!out.score.tracked, "{rule:?}: {:?}", out.score);
        assert_eq!(w.scorer.contact_steps, 1, "{rule:?}");
        // Both rules see the same traffic up to the contact.
        assert_eq!(*contact_at.get_or_insert(out.step), out.step, "{rule:?}");
        assert!(
            out.step >= 2,
            "the car starts clear of the UAV: {}",
            out.step
        );
        let r = w.result();
        assert!(r.collision && r.contact_steps == 1, "{r:?}");
        match rule {
            CollisionRule::Fail => {
                assert_eq!(out.termination, Termination::Collision);
                assert!(w.done() && !r.success);
                assert!(w.step(&HOVER).is_err(), "a collision ended the episode");
            }
            CollisionRule::Untracked => {
                assert_eq!(out.termination, Termination::Running);
                let p = w.uav.pose.position();
                assert!(
                    !w.actors.list[car].contains(p, radius),
                    "pushed out of the car's box: {p:?}"
                );
                assert_ne!(out.uav, uav, "the car moved the UAV");
                let next = w.step(&HOVER).unwrap();
                assert_eq!(next.step, out.step + 1, "the episode goes on");
            }
        }
    }
}

/// A car 7 m ahead of a UAV hovering 3 m up, straight on (the scene is mirror-symmetric about
/// the vertical plane through the camera and the car's centre line), and a 4 m wall 3 m ahead
/// whose inner face lies in that plane: it hides every point of the car left of the plane and
/// none right of it, so in the image it hides exactly the columns left of the centre.
fn pixel_scene(wall_from_y: Option<f32>) -> (World, usize) {
    let uav = Pose4::new(0.0, 0.0, 3.0, 0.0);
    let attrs = car();
    let mut actors = Actors::default();
    let target = actors.park(attrs.clone(), on_ground(&attrs, 7.0, 0.0, 0.0));
    let buildings = wall_from_y
        .map(|y0| {
            wall(
                [3.25, (y0 + 10.0) * 0.5, 2.0],
                [0.25, (10.0 - y0) * 0.5, 2.0],
            )
        })
        .into_iter()
        .collect();
    let w = world(
        buildings,
        actors,
        target,
        uav,
        DistanceCategory::Close,
        Protocol::default(),
        true,
    );
    (w, target)
}

#[test]
fn pixel_visible_fraction_counts_what_the_wall_leaves() {
    // The car drawn alone: its pixels, and those right of the image's centre column.
    let (w, target) = pixel_scene(None);
    let opts = RenderOptions::default();
    let mut solo = Frame::default();
    let camera = w.config.camera;
    let alone = solo_coverage(
        &w.actors.list[target],
        target,
        &camera,
        &w.uav.pose,
        &opts,
        &mut solo,
    );
    let id = target as u32 + 1;
    let right = (0..solo.height)
        .flat_map(|y| (solo.width / 2..solo.width).map(move |x| y * solo.width + x))
        .filter(|&k| solo.ids[k] == id)
        .count();
    assert!(alone >= 100, "the car covers {alone} px");
    let expected = right as f32 / alone as f32;
    assert!(
        (0.45..=0.55).contains(&expected),
        "symmetric: {right} of {alone}"
    );

    // No wall: every pixel the car covers alone is seen.
    let (mut w, _) = pixel_scene(None);
    let out = hover(&mut w);
    let f = out.pixel_visible_fraction.expect("images are on");
    assert!(f > 0.999, "unoccluded: {f}");
    assert!(out.score.tracked);

    // The wall from y = 0 to 10 (the car's left half): the right half is seen.
    let (mut w, _) = pixel_scene(Some(0.0));
    let out = hover(&mut w);
    let f = out.pixel_visible_fraction.unwrap();
    // Exactly the right half's pixels, give or take one on the wall's edge.
    assert!(
        (f - expected).abs() <= 1.0 / alone as f32,
        "half hidden: {f}, expected {expected}"
    );
    // Four of the nine sample points are behind the wall, four not; the centre is on its face.
    let v = out.score.visible_fraction;
    assert!((4.0 / 9.0 - 1e-6..=5.0 / 9.0 + 1e-6).contains(&v), "{v}");
    assert!(out.score.tracked);

    // The wall across the whole view of the car: nothing is seen.
    let (mut w, _) = pixel_scene(Some(-10.0));
    let out = hover(&mut w);
    assert_eq!(out.pixel_visible_fraction, Some(0.0));
    assert_eq!(out.score.visible_fraction, 0.0);
    assert!(!out.score.tracked);

    // Images off: no pixel fraction.
    let mut actors = Actors::default();
    let attrs = car();
    let t = actors.park(attrs.clone(), on_ground(&attrs, 7.0, 0.0, 0.0));
    let mut w = world(
        Vec::new(),
        actors,
        t,
        Pose4::new(0.0, 0.0, 3.0, 0.0),
        DistanceCategory::Close,
        Protocol::default(),
        false,
    );
    assert_eq!(hover(&mut w).pixel_visible_fraction, None);
}

#[test]
fn from_scene_refuses_a_missing_target() {
    let mut actors = Actors::default();
    let attrs = car();
    actors.park(attrs.clone(), on_ground(&attrs, 7.0, 0.0, 0.0));
    let town = Arc::new(Town::hand_made(Vec::new(), BOUNDS));
    let err = World::from_scene(
        town,
        actors,
        1,
        Pose4::new(0.0, 0.0, 3.0, 0.0),
        DistanceCategory::Close,
        Protocol::default(),
        WorldConfig::default(),
    )
    .err()
    .expect("actor 1 does not exist");
    assert!(err.to_string().contains("target"), "{err}");
}
