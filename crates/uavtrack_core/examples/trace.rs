//! Traces one expert episode: `cargo run --release --example trace -- Town06 1002 vehicle close`.

use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::runner::BuiltinPolicy;
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::world::{World, WorldConfig};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let tt = if a[3] == "vehicle" {
        TargetType::Vehicle
    } else {
        TargetType::Pedestrian
    };
    let d = match a[4].as_str() {
        "close" => DistanceCategory::Close,
        "suitable" => DistanceCategory::Suitable,
        _ => DistanceCategory::Far,
    };
    let policy = BuiltinPolicy::parse(a.get(5).map(String::as_str).unwrap_or("expert")).unwrap();
    let spec =
        EpisodeSpec::sample(&a[1], a[2].parse().unwrap(), tt, d, &Protocol::default()).unwrap();
    println!("{}", spec.to_json());
    let mut w = World::new(spec, WorldConfig::default()).unwrap();
    let every: u32 = std::env::var("EVERY")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    while !w.done() {
        let c = policy.act(&mut w);
        let o = w.step(&c).unwrap();
        if o.step.is_multiple_of(every) || !o.score.tracked || o.done() {
            println!(
                "{:3} uav ({:7.1},{:7.1},{:5.1},{:5.2}) tgt ({:7.1},{:7.1},{:4.1},{:5.2}) d {:5.1} fov {} vis {:.2} tr {} miss {} {:?} {:?} rel {:?}",
                o.step, o.uav.x, o.uav.y, o.uav.z, o.uav.yaw, o.target_world.x, o.target_world.y, o.target_world.z, o.target_world.yaw,
                o.score.distance, o.score.in_fov, o.score.visible_fraction, o.score.tracked, o.score.consecutive_misses, o.termination, o.collision,
                o.target_pose.map(|v| (v * 10.0).round() / 10.0)
            );
        }
    }
}
