//! Criterion benchmarks of the core, each beside a peer measured in the same run:
//! - world ticks (50 actors + UAV): hovering UAV against the actors-only tick;
//! - visibility: rapier's BVH query pipeline against a brute-force loop over every collider;
//! - closed-loop expert steps (5 ticks + scoring + expert planning) on 1 and 2 threads.
//!
//! `python benchmarks/core_bench.py` runs this and writes BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;
use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::geometry::CameraModel;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::rng::Rng;
use uavtrack_core::runner::{pool, run_episodes, BuiltinPolicy, VecWorld};
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::town::Town;
use uavtrack_core::visibility::{actor_blocks, target_visibility};
use uavtrack_core::world::{World, WorldConfig, CHUNK_LEN};

fn spec(town: &str, seed: u64, tt: TargetType) -> EpisodeSpec {
    let mut s = EpisodeSpec::sample(
        town,
        seed,
        tt,
        DistanceCategory::Suitable,
        &Protocol::default(),
    )
    .unwrap();
    // Benchmarks measure stepping, not episode ends.
    s.protocol.tolerance = u32::MAX;
    s.protocol.horizon = u32::MAX;
    s
}

fn world_ticks(c: &mut Criterion) {
    let mut g = c.benchmark_group("world_tick");
    g.throughput(Throughput::Elements(1));
    let town = Town::get("Town05").unwrap();
    let mut world = World::new(
        spec("Town05", 1, TargetType::Vehicle),
        WorldConfig::default(),
    )
    .unwrap();
    let mut rng = Rng::new(3);
    g.bench_function("actors_only", |b| {
        b.iter(|| world.actors.tick(&town, 0.04, &mut rng))
    });
    // A step is 5 ticks (actors and UAV) plus scoring; throughput is counted in ticks.
    const STEPS: u64 = 20;
    g.throughput(Throughput::Elements(5 * STEPS));
    let hover = [[0.0f32; 4]; CHUNK_LEN];
    let s = spec("Town05", 1, TargetType::Vehicle);
    g.bench_function("actors_uav_and_scoring", |b| {
        b.iter_batched(
            || World::new(s.clone(), WorldConfig::default()).unwrap(),
            |mut world| {
                for _ in 0..STEPS {
                    black_box(world.step(&hover).unwrap());
                }
            },
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

fn visibility(c: &mut Criterion) {
    let mut g = c.benchmark_group("visibility");
    g.throughput(Throughput::Elements(1));
    let world = World::new(
        spec("Town10HD", 2, TargetType::Pedestrian),
        WorldConfig::default(),
    )
    .unwrap();
    let cam = CameraModel::default();
    let town = world.town.clone();
    g.bench_function("bvh_query_pipeline", |b| {
        b.iter(|| {
            black_box(target_visibility(
                &cam,
                &world.uav.pose,
                &town.scene,
                &world.actors.list,
                world.spec.target,
            ))
        })
    });
    // The peer: the same 9 rays and actor tests, the static scene tested collider by collider.
    let cam_origin = cam.pose(&world.uav.pose).origin;
    let points = world.target().sample_points(0.9);
    g.bench_function("brute_force_static_scene", |b| {
        b.iter(|| {
            let mut visible = 0;
            for p in &points {
                let dir = (*p - cam_origin) * 0.995;
                let blocked =
                    town.scene
                        .cast_ray_brute_force(cam_origin, dir, 1.0)
                        .is_some()
                        || world.actors.list.iter().enumerate().any(|(j, a)| {
                            j != world.spec.target && actor_blocks(a, cam_origin, dir)
                        });
                visible += usize::from(!blocked);
            }
            black_box(visible)
        })
    });
    g.finish();
}

fn closed_loop(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(6));
    let towns = [
        "Town02", "Town05", "Town06", "Town07", "Town10HD", "Town01", "Town03", "Town04",
    ];
    let specs: Vec<EpisodeSpec> = (0..16)
        .map(|k| {
            let tt = if k % 2 == 0 {
                TargetType::Vehicle
            } else {
                TargetType::Pedestrian
            };
            let mut s = EpisodeSpec::sample(
                towns[k % towns.len()],
                100 + k as u64,
                tt,
                DistanceCategory::Suitable,
                &Protocol::default(),
            )
            .unwrap();
            s.protocol.horizon = 150;
            s
        })
        .collect();
    let config = WorldConfig::default();
    // Evaluation runs whole episodes in parallel; count the steps they take (deterministic).
    for (name, policy) in [
        ("expert", BuiltinPolicy::Expert),
        ("hover", BuiltinPolicy::Hover),
    ] {
        let steps: u32 = run_episodes(&specs, policy, &config, 1)
            .unwrap()
            .iter()
            .map(|r| r.steps)
            .sum();
        g.throughput(Throughput::Elements(u64::from(steps)));
        for threads in [1usize, 2] {
            let pool = pool(threads).unwrap();
            g.bench_function(format!("episodes_{name}_{threads}_threads"), |b| {
                b.iter(|| {
                    pool.install(|| {
                        black_box(run_episodes(&specs, policy, &config, threads).unwrap())
                    })
                })
            });
        }
    }
    // The VecEnv path: all worlds advance one step per call (fork-join every step).
    const STEPS: usize = 50;
    let endless: Vec<EpisodeSpec> = specs
        .iter()
        .map(|s| {
            let mut s = s.clone();
            s.protocol.tolerance = u32::MAX;
            s.protocol.horizon = u32::MAX;
            s
        })
        .collect();
    g.throughput(Throughput::Elements((endless.len() * STEPS) as u64));
    for threads in [1usize, 2] {
        g.bench_function(format!("vecworld_expert_{threads}_threads"), |b| {
            b.iter_batched(
                || VecWorld::new(endless.clone(), config, threads).unwrap(),
                |mut vw| {
                    for _ in 0..STEPS {
                        black_box(vw.step_builtin(BuiltinPolicy::Expert).unwrap());
                    }
                },
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = world_ticks, visibility, closed_loop
}
criterion_main!(benches);
