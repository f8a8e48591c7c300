//! The static part of a town as rapier colliders (ground, buildings, poles, tree trunks and
//! canopies) in a broad-phase BVH, and the parry queries the world needs against it.

use crate::geometry::Vec3;
use crate::town::{Building, Obstacle, ObstacleKind};
use rapier3d::math::Pose;
use rapier3d::parry::query::{DefaultQueryDispatcher, ShapeCastOptions};
use rapier3d::parry::shape::Ball;
use rapier3d::prelude::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, IntegrationParameters,
    QueryFilter, QueryPipeline, Ray, RigidBodySet,
};

/// What a static collider is; stored in the collider's `user_data`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StaticKind {
    Ground,
    Building,
    Pole,
    Tree,
}

impl StaticKind {
    fn code(self) -> u128 {
        match self {
            StaticKind::Ground => 0,
            StaticKind::Building => 1,
            StaticKind::Pole => 2,
            StaticKind::Tree => 3,
        }
    }
    fn from_code(c: u128) -> Self {
        match c & 0xff {
            1 => StaticKind::Building,
            2 => StaticKind::Pole,
            3 => StaticKind::Tree,
            _ => StaticKind::Ground,
        }
    }
}

/// A hit against the static scene.
#[derive(Clone, Copy, Debug)]
pub struct StaticHit {
    pub toi: f32,
    pub kind: StaticKind,
    pub normal: Vec3,
}

pub struct StaticScene {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
}

impl StaticScene {
    pub fn build(buildings: &[Building], obstacles: &[Obstacle], bounds: [f32; 4]) -> Self {
        let mut colliders = ColliderSet::new();
        let mut handles: Vec<ColliderHandle> = Vec::new();
        let mut add =
            |builder: ColliderBuilder, kind: StaticKind, handles: &mut Vec<ColliderHandle>| {
                handles.push(colliders.insert(builder.user_data(kind.code()).build()));
            };
        let (cx, cy) = ((bounds[0] + bounds[2]) * 0.5, (bounds[1] + bounds[3]) * 0.5);
        let (hx, hy) = (
            (bounds[2] - bounds[0]) * 0.5 + 200.0,
            (bounds[3] - bounds[1]) * 0.5 + 200.0,
        );
        add(
            ColliderBuilder::cuboid(hx, hy, 1.0).translation(Vec3::new(cx, cy, -1.0)),
            StaticKind::Ground,
            &mut handles,
        );
        for b in buildings {
            add(
                ColliderBuilder::cuboid(b.half[0], b.half[1], b.half[2]).translation(Vec3::new(
                    b.center[0],
                    b.center[1],
                    b.center[2],
                )),
                StaticKind::Building,
                &mut handles,
            );
        }
        for o in obstacles {
            let trunk_h = o.trunk_height();
            let kind = match o.kind {
                ObstacleKind::Pole => StaticKind::Pole,
                ObstacleKind::Tree => StaticKind::Tree,
            };
            add(
                ColliderBuilder::cuboid(o.radius, o.radius, trunk_h * 0.5).translation(Vec3::new(
                    o.position[0],
                    o.position[1],
                    trunk_h * 0.5,
                )),
                kind,
                &mut handles,
            );
            if o.kind == ObstacleKind::Tree {
                add(
                    ColliderBuilder::ball(o.canopy).translation(Vec3::new(
                        o.position[0],
                        o.position[1],
                        o.canopy_center(),
                    )),
                    kind,
                    &mut handles,
                );
            }
        }
        let bodies = RigidBodySet::new();
        let mut broad_phase = BroadPhaseBvh::new();
        let mut events = Vec::new();
        broad_phase.update(
            &IntegrationParameters::default(),
            &colliders,
            &bodies,
            &handles,
            &[],
            &mut events,
        );
        Self {
            bodies,
            colliders,
            broad_phase,
        }
    }

    fn pipeline(&self) -> QueryPipeline<'_> {
        self.broad_phase.as_query_pipeline(
            &DefaultQueryDispatcher,
            &self.bodies,
            &self.colliders,
            QueryFilter::default(),
        )
    }

    fn kind_of(&self, h: ColliderHandle) -> StaticKind {
        self.colliders
            .get(h)
            .map(|c| StaticKind::from_code(c.user_data))
            .unwrap_or(StaticKind::Ground)
    }

    pub fn collider_count(&self) -> usize {
        self.colliders.len()
    }

    /// First static hit along `origin + t * dir` for t in [0, max_toi] (`dir` need not be unit).
    pub fn cast_ray(&self, origin: Vec3, dir: Vec3, max_toi: f32) -> Option<StaticHit> {
        let ray = Ray::new(origin, dir);
        self.pipeline()
            .cast_ray_and_get_normal(&ray, max_toi, true)
            .map(|(h, hit)| StaticHit {
                toi: hit.time_of_impact,
                kind: self.kind_of(h),
                normal: hit.normal,
            })
    }

    /// The same query as [`Self::cast_ray`] without the BVH: every collider is tested. The
    /// reference for tests and the peer in benchmarks.
    pub fn cast_ray_brute_force(&self, origin: Vec3, dir: Vec3, max_toi: f32) -> Option<f32> {
        let ray = Ray::new(origin, dir);
        self.colliders
            .iter()
            .filter_map(|(_, c)| c.shape().cast_ray(c.position(), &ray, max_toi, true))
            .min_by(f32::total_cmp)
    }

    /// Sweeps a ball of `radius` from `pos` by `motion`; the first hit as a fraction of `motion`.
    /// A ball that starts in contact always hits at 0.
    pub fn cast_ball(&self, pos: Vec3, radius: f32, motion: Vec3) -> Option<StaticHit> {
        self.sweep(pos, radius, motion, true)
    }

    /// Like [`Self::cast_ball`], but a ball starting in contact may move away from the surface.
    pub fn cast_ball_separating(&self, pos: Vec3, radius: f32, motion: Vec3) -> Option<StaticHit> {
        self.sweep(pos, radius, motion, false)
    }

    fn sweep(
        &self,
        pos: Vec3,
        radius: f32,
        motion: Vec3,
        stop_at_penetration: bool,
    ) -> Option<StaticHit> {
        let ball = Ball::new(radius);
        let opts = ShapeCastOptions {
            max_time_of_impact: 1.0,
            target_distance: 0.0,
            stop_at_penetration,
            compute_impact_geometry_on_penetration: true,
        };
        self.pipeline()
            .cast_shape(&Pose::from_translation(pos), motion, &ball, opts)
            .map(|(h, hit)| StaticHit {
                toi: hit.time_of_impact,
                kind: self.kind_of(h),
                normal: hit.normal1,
            })
    }

    /// Whether a ball at `pos` overlaps any static collider.
    pub fn ball_overlaps(&self, pos: Vec3, radius: f32) -> bool {
        let ball = Ball::new(radius);
        let pipeline = self.pipeline();
        let mut it = pipeline.intersect_shape(Pose::from_translation(pos), &ball);
        it.next().is_some()
    }

    /// The nearest static surface point within `max_dist` of `p` and its kind.
    pub fn nearest(&self, p: Vec3, max_dist: f32) -> Option<(Vec3, StaticKind)> {
        self.pipeline()
            .project_point(p, max_dist, true)
            .map(|(h, proj)| (proj.point, self.kind_of(h)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::town::Town;

    #[test]
    fn bvh_agrees_with_brute_force() {
        let town = Town::get("Town10HD", crate::town::RoadSource::Carla).unwrap();
        let mut rng = Rng::new(17);
        let b = town.bounds;
        let mut hits = 0;
        for _ in 0..400 {
            let o = Vec3::new(
                rng.range(b[0], b[2]),
                rng.range(b[1], b[3]),
                rng.range(0.5, 40.0),
            );
            let d = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-0.6, 0.3),
            ) * 80.0;
            let fast = town.scene.cast_ray(o, d, 1.0).map(|h| h.toi);
            let slow = town.scene.cast_ray_brute_force(o, d, 1.0);
            match (fast, slow) {
                (Some(a), Some(b)) => {
                    assert!((a - b).abs() < 1e-4, "{a} vs {b}");
                    hits += 1;
                }
                (None, None) => {}
                other => panic!("disagree: {other:?}"),
            }
        }
        assert!(hits > 100, "{hits}");
    }

    fn one_building() -> StaticScene {
        let b = Building {
            center: [20.0, 0.0, 10.0],
            half: [5.0, 5.0, 10.0],
            color: [0, 0, 0],
        };
        StaticScene::build(&[b], &[], [-100.0, -100.0, 100.0, 100.0])
    }

    #[test]
    fn ray_hits_building_face() {
        let s = one_building();
        let hit = s
            .cast_ray(Vec3::new(0.0, 0.0, 5.0), Vec3::new(1.0, 0.0, 0.0), 100.0)
            .unwrap();
        assert!((hit.toi - 15.0).abs() < 1e-3);
        assert_eq!(hit.kind, StaticKind::Building);
        assert!(s
            .cast_ray(Vec3::new(0.0, 0.0, 25.0), Vec3::new(1.0, 0.0, 0.0), 100.0)
            .is_none());
    }

    #[test]
    fn ground_is_solid() {
        let s = one_building();
        let hit = s
            .cast_ray(Vec3::new(0.0, 0.0, 5.0), Vec3::new(0.0, 0.0, -1.0), 100.0)
            .unwrap();
        assert!((hit.toi - 5.0).abs() < 1e-3);
        assert_eq!(hit.kind, StaticKind::Ground);
    }

    #[test]
    fn ball_sweep_stops_at_the_wall() {
        let s = one_building();
        let hit = s
            .cast_ball(Vec3::new(0.0, 0.0, 5.0), 0.5, Vec3::new(20.0, 0.0, 0.0))
            .unwrap();
        assert!((hit.toi * 20.0 - 14.5).abs() < 1e-2, "{}", hit.toi);
        assert!(s.ball_overlaps(Vec3::new(15.2, 0.0, 5.0), 0.5));
        assert!(!s.ball_overlaps(Vec3::new(13.0, 0.0, 5.0), 0.5));
        let (p, kind) = s.nearest(Vec3::new(14.0, 0.0, 5.0), 2.0).unwrap();
        assert_eq!(kind, StaticKind::Building);
        assert!((p.x - 15.0).abs() < 1e-3);
    }
}
