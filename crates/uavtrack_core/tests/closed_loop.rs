//! Closed-loop behaviour and determinism of whole episodes.

use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::protocol::{CollisionRule, Protocol};
use uavtrack_core::runner::{run_episode, run_episodes, BuiltinPolicy, VecWorld};
use uavtrack_core::scoring::{aggregate, DistanceCategory, Termination};
use uavtrack_core::world::{World, WorldConfig, CHUNK_LEN};

fn specs(town: &str, n: u64, tt: TargetType, d: DistanceCategory) -> Vec<EpisodeSpec> {
    (0..n)
        .map(|k| EpisodeSpec::sample(town, 500 + k, tt, d, &Protocol::default()).unwrap())
        .collect()
}

#[test]
fn the_expert_tracks_and_hovering_loses() {
    let config = WorldConfig::default();
    for (town, tt, d) in [
        ("Town05", TargetType::Vehicle, DistanceCategory::Suitable),
        ("Town10HD", TargetType::Pedestrian, DistanceCategory::Far),
        ("Town03", TargetType::Vehicle, DistanceCategory::Close),
    ] {
        let s = specs(town, 6, tt, d);
        let expert = aggregate(&run_episodes(&s, BuiltinPolicy::Expert, &config, 2).unwrap());
        let hover = aggregate(&run_episodes(&s, BuiltinPolicy::Hover, &config, 2).unwrap());
        assert!(expert.sr >= 0.8, "{town} expert {expert:?}");
        assert!(expert.atf > 400.0, "{town} expert {expert:?}");
        assert_eq!(hover.successes, 0, "{town} hover {hover:?}");
        assert!(hover.atf < 100.0, "{town} hover {hover:?}");
    }
}

#[test]
fn perturbed_expert_recovers() {
    let s = specs("Town02", 4, TargetType::Vehicle, DistanceCategory::Far);
    let a =
        aggregate(&run_episodes(&s, BuiltinPolicy::Perturbed, &WorldConfig::default(), 2).unwrap());
    assert!(a.sr >= 0.75, "{a:?}");
}

#[test]
fn same_spec_same_trajectory_bit_for_bit() {
    let spec = EpisodeSpec::sample(
        "Town07",
        42,
        TargetType::Pedestrian,
        DistanceCategory::Close,
        &Protocol::default(),
    )
    .unwrap();
    let trace = |spec: &EpisodeSpec| {
        let mut w = World::new(spec.clone(), WorldConfig::default()).unwrap();
        let mut out = Vec::new();
        for _ in 0..120 {
            if w.done() {
                break;
            }
            let c = BuiltinPolicy::Perturbed.act(&mut w);
            let o = w.step(&c).unwrap();
            out.push([
                o.uav.x.to_bits(),
                o.uav.y.to_bits(),
                o.uav.z.to_bits(),
                o.uav.yaw.to_bits(),
                o.target_world.x.to_bits(),
                o.score.visible_fraction.to_bits(),
            ]);
        }
        out
    };
    assert_eq!(trace(&spec), trace(&spec));
    let other = EpisodeSpec::sample(
        "Town07",
        43,
        TargetType::Pedestrian,
        DistanceCategory::Close,
        &Protocol::default(),
    )
    .unwrap();
    assert_ne!(trace(&spec), trace(&other));
}

#[test]
fn results_do_not_depend_on_thread_count() {
    let s = specs("Town01", 6, TargetType::Vehicle, DistanceCategory::Far);
    let config = WorldConfig::default();
    let one = run_episodes(&s, BuiltinPolicy::Perturbed, &config, 1).unwrap();
    let two = run_episodes(&s, BuiltinPolicy::Perturbed, &config, 2).unwrap();
    assert_eq!(one, two);
    let single: Vec<_> = s
        .iter()
        .map(|x| run_episode(x, BuiltinPolicy::Perturbed, &config).unwrap())
        .collect();
    assert_eq!(one, single);

    // VecWorld steps the same worlds through the same code path.
    let mut vw = VecWorld::new(s.clone(), config, 2).unwrap();
    while vw.worlds.iter().any(|w| !w.done()) {
        vw.step_builtin(BuiltinPolicy::Perturbed).unwrap();
    }
    let batched: Vec<_> = vw.worlds.iter().map(|w| w.result()).collect();
    assert_eq!(batched, one);
}

#[test]
fn invalid_control_holds_the_pose_and_goes_on() {
    let spec = EpisodeSpec::sample(
        "Town02",
        3,
        TargetType::Vehicle,
        DistanceCategory::Close,
        &Protocol::default(),
    )
    .unwrap();
    let mut w = World::new(spec, WorldConfig::default()).unwrap();
    let before = w.uav.pose;
    let mut chunk = [[0.5f32; 4]; CHUNK_LEN];
    chunk[3][1] = f32::NAN;
    let o = w.step(&chunk).unwrap();
    assert!(!o.score.valid_control && !o.score.tracked);
    assert_eq!(o.uav, before);
    assert_eq!(o.termination, Termination::Running);
    let o = w.step(&[[1.0e9, 0.0, 0.0, 0.0]; CHUNK_LEN]).unwrap();
    assert!(!o.score.valid_control);
    let o = w.step(&[[0.0; 4]; CHUNK_LEN]).unwrap();
    assert!(o.score.valid_control);
    assert_eq!(w.result().invalid_controls, 2);
    assert!(w.step(&[[0.0; 4]; 3]).is_err());
}

/// An episode in which the UAV flies sideways at full speed into the buildings beside the
/// street, under a collision rule, with the tolerance given.
fn fly_into_a_building(rule: CollisionRule, tolerance: u32) -> (World, [[f32; 4]; CHUNK_LEN]) {
    let mut spec = EpisodeSpec::sample(
        "Town10HD",
        8,
        TargetType::Vehicle,
        DistanceCategory::Close,
        &Protocol::default(),
    )
    .unwrap();
    spec.protocol.collisions = rule;
    spec.protocol.tolerance = tolerance;
    spec.protocol.horizon = 1000;
    let w = World::new(spec, WorldConfig::default()).unwrap();
    let p = w.uav.pose;
    let nearest = w
        .town
        .buildings
        .iter()
        .min_by(|a, b| {
            let da = (a.center[0] - p.x).hypot(a.center[1] - p.y);
            let db = (b.center[0] - p.x).hypot(b.center[1] - p.y);
            da.total_cmp(&db)
        })
        .unwrap();
    assert!(
        nearest.half[2] * 2.0 > p.z + 1.0,
        "the building is taller than the UAV flies"
    );
    let toward = p.world_to_body(uavtrack_core::geometry::Vec3::new(
        nearest.center[0],
        nearest.center[1],
        p.z,
    ));
    let dir = toward / toward.length();
    let mut chunk = [[0.0f32; 4]; CHUNK_LEN];
    for (i, c) in chunk.iter_mut().enumerate() {
        let s = 1.3 * (i + 1) as f32;
        *c = [dir.x * s, dir.y * s, 0.0, 0.0];
    }
    (w, chunk)
}

#[test]
fn a_collision_ends_the_episode_under_the_fail_rule() {
    // Losing the target must not end the episode first.
    let (mut w, chunk) = fly_into_a_building(CollisionRule::Fail, 1000);
    let mut steps = 0;
    while !w.done() && steps < 200 {
        w.step(&chunk).unwrap();
        steps += 1;
    }
    let r = w.result();
    assert_eq!(r.termination, Termination::Collision, "{r:?}");
    assert!(r.collision && !r.success);
    assert!(
        w.step(&chunk).is_err(),
        "stepping a finished episode is an error"
    );
}

#[test]
fn steps_in_contact_are_untracked_under_the_untracked_rule() {
    let (mut w, chunk) = fly_into_a_building(CollisionRule::Untracked, 15);
    let start = w.uav.pose;
    while !w.done() {
        w.step(&chunk).unwrap();
    }
    let r = w.result();
    // Pressing against the wall is a run of untracked steps: a fatal failure, not a collision.
    assert_eq!(r.termination, Termination::Lost, "{r:?}");
    assert!(r.collision && r.contact_steps >= 1 && r.contact_steps <= r.steps);
    assert!(r.tracked_steps + r.contact_steps <= r.steps);
    // The UAV stopped at the wall: it is still outside every building.
    let p = w.uav.pose.position();
    assert!(!w.town.scene.ball_overlaps(p, 0.2), "{start:?} -> {p:?}");
}
