//! Prints expert / hover SR and ATF per cell: `cargo run --release --example expert_sr -- 20 expert`.

use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::{EpisodeSpec, SamplerOptions};
use uavtrack_core::runner::{run_episodes, BuiltinPolicy};
use uavtrack_core::scoring::{aggregate, DistanceCategory, Termination};
use uavtrack_core::town::{SEEN_TOWNS, UNSEEN_TOWNS};
use uavtrack_core::world::WorldConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let policy = BuiltinPolicy::parse(args.get(2).map(String::as_str).unwrap_or("expert")).unwrap();
    let config = WorldConfig::default();
    for (label, towns) in [("seen", &SEEN_TOWNS[..]), ("unseen", &UNSEEN_TOWNS[..])] {
        for tt in [TargetType::Vehicle, TargetType::Pedestrian] {
            for d in DistanceCategory::ALL {
                let specs: Vec<EpisodeSpec> = (0..n)
                    .map(|k| {
                        let town = towns[(k as usize) % towns.len()];
                        EpisodeSpec::sample(town, 1000 + k, tt, d, &SamplerOptions::default())
                            .unwrap()
                    })
                    .collect();
                let t0 = std::time::Instant::now();
                let rs = run_episodes(&specs, policy, &config, 0).unwrap();
                let a = aggregate(&rs);
                let fails: Vec<String> = rs
                    .iter()
                    .filter(|r| !r.success)
                    .map(|r| {
                        format!(
                            "{}:{}:{}@{}",
                            r.town,
                            r.seed,
                            r.termination.as_str(),
                            r.steps
                        )
                    })
                    .collect();
                let coll = rs
                    .iter()
                    .filter(|r| r.termination == Termination::Collision)
                    .count();
                println!(
                    "{label:6} {:10} {:8} SR {:.2} ATF {:6.1} coll {coll} ({:.1}s) {}",
                    tt.as_str(),
                    d.as_str(),
                    a.sr,
                    a.atf,
                    t0.elapsed().as_secs_f32(),
                    fails.join(" ")
                );
            }
        }
    }
}
