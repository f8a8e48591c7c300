//! Criterion benchmarks of the core, each beside a peer measured in the same run:
//! - world ticks (50 actors + UAV): hovering UAV against the actors-only tick, and the
//!   actors-only tick against itself plus the rapier body writes it no longer does;
//! - visibility: rapier's BVH query pipeline against a brute-force loop over every collider;
//! - actor queries (one step: 5 ticks of the UAV's point test and ball sweep against the 50
//!   actors, then the 9 visibility rays): the linear scan with its sphere pre-test against a
//!   rapier query pipeline over the actors' colliders, refreshed every tick, and the same
//!   pipeline's queries alone (no refresh: the bound a BVH could reach);
//! - closed-loop expert steps (5 ticks + scoring + expert planning) on 1 and 2 threads.
//!
//! `python benchmarks/core_bench.py` runs this and writes BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use rapier3d::math::{Pose, Rot3};
use rapier3d::parry::bounding_volume::Aabb;
use rapier3d::parry::partitioning::{Bvh, BvhBuildStrategy, BvhWorkspace};
use rapier3d::parry::query::{DefaultQueryDispatcher, ShapeCastOptions};
use rapier3d::parry::shape::{Ball, Cuboid};
use rapier3d::prelude::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, IntegrationParameters,
    QueryFilter, Ray, RigidBodyBuilder, RigidBodyHandle, RigidBodySet,
};
use std::hint::black_box;
use std::time::Duration;
use uavtrack_core::actors::Actor;
use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::geometry::CameraModel;
use uavtrack_core::geometry::Vec3;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::rng::Rng;
use uavtrack_core::runner::{pool, run_episodes, BuiltinPolicy, VecWorld};
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::uav::cast_against_actors;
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
    let mut world = World::new(
        spec("Town05", 1, TargetType::Vehicle),
        WorldConfig::default(),
    )
    .unwrap();
    // the world's own town: its actors were spawned on its roads
    let town = world.town.clone();
    let mut rng = Rng::new(3);
    g.bench_function("actors_only", |b| {
        b.iter(|| world.actors.tick(&town, 0.04, &mut rng))
    });
    // The peer: the same tick plus what the actors did until their rapier kinematic bodies were
    // removed (nothing read them): every body's pose and velocity written after each tick.
    let mut bodies = RigidBodySet::new();
    let handles: Vec<RigidBodyHandle> = world
        .actors
        .list
        .iter()
        .map(|_| bodies.insert(RigidBodyBuilder::kinematic_position_based().build()))
        .collect();
    g.bench_function("actors_and_removed_body_writes", |b| {
        b.iter(|| {
            world.actors.tick(&town, 0.04, &mut rng);
            for (h, a) in handles.iter().zip(&world.actors.list) {
                if let Some(body) = bodies.get_mut(*h) {
                    let pose = actor_pose(a);
                    body.set_next_kinematic_position(pose);
                    body.set_position(pose, false);
                    body.set_linvel(a.velocity, false);
                }
            }
        })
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

/// The actors' boxes as rapier colliders in a broad-phase BVH: what the actors' bodies would
/// have to become to serve the queries.
struct ActorBvh {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    handles: Vec<ColliderHandle>,
    broad_phase: BroadPhaseBvh,
    params: IntegrationParameters,
}

fn actor_pose(a: &Actor) -> Pose {
    Pose::from_parts(a.pose.position(), Rot3::from_rotation_z(a.pose.yaw))
}

impl ActorBvh {
    fn new(actors: &[Actor]) -> Self {
        let mut colliders = ColliderSet::new();
        let handles = actors
            .iter()
            .map(|a| {
                colliders.insert(
                    ColliderBuilder::cuboid(a.half.x, a.half.y, a.half.z)
                        .position(actor_pose(a))
                        .build(),
                )
            })
            .collect();
        let mut bvh = Self {
            bodies: RigidBodySet::new(),
            colliders,
            handles,
            broad_phase: BroadPhaseBvh::new(),
            params: IntegrationParameters::default(),
        };
        bvh.sync(actors);
        bvh
    }

    /// Moves the colliders to the actors' poses and refits the BVH (once per tick).
    fn sync(&mut self, actors: &[Actor]) {
        for (h, a) in self.handles.iter().zip(actors) {
            if let Some(c) = self.colliders.get_mut(*h) {
                c.set_position(actor_pose(a));
            }
        }
        let mut events = Vec::new();
        self.broad_phase.update(
            &self.params,
            &self.colliders,
            &self.bodies,
            &self.handles,
            &[],
            &mut events,
        );
    }

    /// The scan's three queries through the query pipeline; returns a checksum.
    fn queries(&self, actors: &[Actor], q: &Queries) -> f32 {
        let all = QueryFilter::default();
        let pipe = |f| {
            self.broad_phase.as_query_pipeline(
                &DefaultQueryDispatcher,
                &self.bodies,
                &self.colliders,
                f,
            )
        };
        let p = pipe(all);
        let mut sum = 0.0;
        // hit_by_actor: candidates by AABB, then the exact grown-box test.
        let r = Vec3::splat(q.radius);
        let hit = p
            .intersect_aabb_conservative(Aabb::new(q.pos - r, q.pos + r))
            .any(|(h, _)| {
                let i = self.handles.iter().position(|k| *k == h).unwrap();
                actors[i].contains(q.pos, q.radius)
            });
        sum += f32::from(u8::from(hit));
        let opts = ShapeCastOptions {
            max_time_of_impact: 1.0,
            stop_at_penetration: true,
            ..Default::default()
        };
        if let Some((_, h)) = p.cast_shape(
            &Pose::from_translation(q.pos),
            q.motion,
            &Ball::new(q.radius),
            opts,
        ) {
            sum += h.time_of_impact;
        }
        sum
    }

    fn rays(&self, q: &Queries, target: usize) -> usize {
        let f = QueryFilter::default().exclude_collider(self.handles[target]);
        let p = self.broad_phase.as_query_pipeline(
            &DefaultQueryDispatcher,
            &self.bodies,
            &self.colliders,
            f,
        );
        q.rays
            .iter()
            .filter(|d| {
                p.intersect_ray(Ray::new(q.origin, **d), 1.0, true)
                    .next()
                    .is_none()
            })
            .count()
    }
}

fn aabbs(actors: &[Actor]) -> Vec<Aabb> {
    actors
        .iter()
        .map(|a| Cuboid::new(a.half).aabb(&actor_pose(a)))
        .collect()
}

/// One step's actor queries, taken from a running episode.
struct Queries {
    pos: Vec3,
    motion: Vec3,
    radius: f32,
    origin: Vec3,
    rays: Vec<Vec3>,
}

fn scan_queries(actors: &[Actor], q: &Queries) -> f32 {
    let hit = actors.iter().any(|a| a.contains(q.pos, q.radius));
    let toi = cast_against_actors(q.pos, q.motion, q.radius, actors).map_or(0.0, |h| h.0);
    f32::from(u8::from(hit)) + toi
}

fn scan_rays(actors: &[Actor], q: &Queries, target: usize) -> usize {
    q.rays
        .iter()
        .filter(|d| {
            !actors
                .iter()
                .enumerate()
                .any(|(j, a)| j != target && actor_blocks(a, q.origin, **d))
        })
        .count()
}

fn actor_queries(c: &mut Criterion) {
    let mut g = c.benchmark_group("actor_queries");
    // The expert follows a vehicle through Town05's traffic for 40 steps; each step's actor
    // poses (after each of its 5 ticks) and the UAV's queries are recorded, then replayed.
    const TICKS: usize = 5;
    let mut world = World::new(
        spec("Town05", 1, TargetType::Vehicle),
        WorldConfig::default(),
    )
    .unwrap();
    let target = world.spec.target;
    let cam = CameraModel::default();
    let radius = world.config.limits.radius;
    let mut steps: Vec<(Vec<Vec<Actor>>, Queries)> = Vec::new();
    for _ in 0..40 {
        let chunk = BuiltinPolicy::Expert.act(&mut world);
        let before = world.uav.pose;
        let mut ticks = Vec::new();
        let mut probe = world.actors.clone();
        let mut traffic = Rng::new(steps.len() as u64);
        for _ in 0..TICKS {
            probe.tick(&world.town, 0.04, &mut traffic);
            ticks.push(probe.list.clone());
        }
        black_box(world.step(&chunk).unwrap());
        let cam_origin = cam.pose(&world.uav.pose).origin;
        let rays = world
            .target()
            .sample_points(0.9)
            .iter()
            .map(|p| (*p - cam_origin) * 0.995)
            .collect();
        let q = Queries {
            pos: before.position(),
            motion: world.uav.pose.position() - before.position(),
            radius,
            origin: cam_origin,
            rays,
        };
        steps.push((ticks, q));
    }
    g.throughput(Throughput::Elements(steps.len() as u64));
    // Both must agree before their speed is compared.
    let mut bvh = ActorBvh::new(&steps[0].0[0]);
    for (ticks, q) in &steps {
        for list in ticks {
            bvh.sync(list);
            assert_eq!(
                bvh.queries(list, q),
                scan_queries(list, q),
                "the pipeline and the scan disagree"
            );
        }
        assert_eq!(
            bvh.rays(q, target),
            scan_rays(ticks[TICKS - 1].as_slice(), q, target)
        );
    }
    g.bench_function("scan", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for (ticks, q) in &steps {
                for list in ticks {
                    sum += scan_queries(list, q);
                }
                sum += scan_rays(&ticks[TICKS - 1], q, target) as f32;
            }
            black_box(sum)
        })
    });
    g.bench_function("bvh_refit_every_tick", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for (ticks, q) in &steps {
                for list in ticks {
                    bvh.sync(list);
                    sum += bvh.queries(list, q);
                }
                sum += bvh.rays(q, target) as f32;
            }
            black_box(sum)
        })
    });
    // The queries alone against one fixed BVH (the first tick's poses for every step).
    let fixed: Vec<Vec<Actor>> = vec![steps[0].0[0].clone(); 1];
    let mut still = ActorBvh::new(&fixed[0]);
    still.sync(&fixed[0]);
    g.bench_function("bvh_queries_only", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for (_, q) in &steps {
                for _ in 0..TICKS {
                    sum += still.queries(&fixed[0], q);
                }
                sum += still.rays(q, target) as f32;
            }
            black_box(sum)
        })
    });
    // The cheapest refresh there is, queries left out: the 50 boxes' AABBs into a bare parry
    // BVH (leaf updates and one refit per tick, no collider set, no pair events).
    let mut tree = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs(&steps[0].0[0]));
    let mut ws = BvhWorkspace::default();
    g.bench_function("bare_bvh_refit_only", |b| {
        b.iter(|| {
            for (ticks, _) in &steps {
                for list in ticks {
                    for (i, a) in list.iter().enumerate() {
                        let aabb = Cuboid::new(a.half).aabb(&actor_pose(a));
                        tree.insert_or_update_partially(aabb, i as u32, 0.0);
                    }
                    tree.refit(&mut ws);
                }
            }
            black_box(tree.root_aabb())
        })
    });
    g.bench_function("scan_queries_only", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for (_, q) in &steps {
                for _ in 0..TICKS {
                    sum += scan_queries(&fixed[0], q);
                }
                sum += scan_rays(&fixed[0], q, target) as f32;
            }
            black_box(sum)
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
    targets = world_ticks, visibility, actor_queries, closed_loop
}
criterion_main!(benches);
