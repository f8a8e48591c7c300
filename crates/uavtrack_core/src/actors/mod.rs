//! Vehicles and pedestrians: their attributes (from which instructions are phrased) and their
//! motion (lane following with speed profiles and car following; walking, crossing, pausing).
//! The UAV's collision queries and the visibility rays test the actors' boxes by a linear scan
//! with a sphere pre-test: with 50 actors that beats refreshing a BVH every tick (see the
//! `actor_queries` benchmarks).

use crate::geometry::{Pose4, Vec3};
use crate::rng::Rng;
use crate::town::carla::NetworkRoads;
use crate::town::Town;
use lane_motion::LaneMotion;
use motion::{
    choose_next_edge, cruise_speed, drive, leader_gap, pedestrian_xy_yaw, seg_len, vehicle_xy_yaw,
    walk, Footprint,
};
pub use motion::{PedestrianMotion, VehicleMotion};

mod attributes;
pub mod lane_motion;
mod motion;
use attributes::paint;
pub use attributes::{
    palette, sample_pedestrian_attributes, sample_vehicle_attributes, AgeBracket, Attributes,
    Gender,
};
use serde::{Deserialize, Serialize};

pub use crate::protocol::{N_PEDESTRIANS, N_VEHICLES};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum TargetType {
    Vehicle,
    Pedestrian,
}

impl TargetType {
    pub const ALL: [TargetType; 2] = [Self::Vehicle, Self::Pedestrian];

    pub fn as_str(self) -> &'static str {
        match self {
            TargetType::Vehicle => "vehicle",
            TargetType::Pedestrian => "pedestrian",
        }
    }
}

impl std::str::FromStr for TargetType {
    type Err = crate::CoreError;

    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "vehicle" => Ok(Self::Vehicle),
            "pedestrian" => Ok(Self::Pedestrian),
            _ => Err(crate::error::invalid(
                "target_type",
                format!("{s:?}"),
                "\"vehicle\" or \"pedestrian\"",
            )),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ActorKind {
    Car,
    Bicycle,
    Motorcycle,
    Pedestrian,
}

impl ActorKind {
    pub fn target_type(self) -> TargetType {
        if self == ActorKind::Pedestrian {
            TargetType::Pedestrian
        } else {
            TargetType::Vehicle
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            ActorKind::Car => "car",
            ActorKind::Bicycle => "bicycle",
            ActorKind::Motorcycle => "motorcycle",
            ActorKind::Pedestrian => "pedestrian",
        }
    }
}

#[derive(Clone, Debug)]
pub enum Motion {
    /// On the procedural grid.
    Vehicle(VehicleMotion),
    /// On a CARLA town's lane graph.
    Lane(LaneMotion),
    Pedestrian(PedestrianMotion),
    /// Does not move (hand-made scenes, tests).
    Parked,
}

/// One actor of the episode.
#[derive(Clone, Debug)]
pub struct Actor {
    pub attrs: Attributes,
    /// Centre of the bounding box; yaw is the heading.
    pub pose: Pose4,
    pub velocity: Vec3,
    pub half: Vec3,
    pub motion: Motion,
}

impl Actor {
    pub fn is_vehicle(&self) -> bool {
        self.attrs.kind != ActorKind::Pedestrian
    }

    /// Whether a world point lies inside the actor's box grown by `margin`.
    pub fn contains(&self, p: Vec3, margin: f32) -> bool {
        let b = self.pose.world_to_body(p);
        b.x.abs() <= self.half.x + margin
            && b.y.abs() <= self.half.y + margin
            && b.z.abs() <= self.half.z + margin
    }

    /// The nearest point to `p` outside the box grown by `margin`, leaving through a side, the
    /// front, the back or the top (never the ground), among those that `free` accepts; over the
    /// top if none is.
    pub fn push_out(&self, p: Vec3, margin: f32, free: impl Fn(Vec3) -> bool) -> Vec3 {
        let b = self.pose.world_to_body(p);
        let h = self.half + Vec3::splat(margin);
        let exits = [
            (h.x - b.x, Vec3::new(h.x, b.y, b.z)),
            (h.x + b.x, Vec3::new(-h.x, b.y, b.z)),
            (h.y - b.y, Vec3::new(b.x, h.y, b.z)),
            (h.y + b.y, Vec3::new(b.x, -h.y, b.z)),
            (h.z - b.z, Vec3::new(b.x, b.y, h.z)),
        ];
        let mut order: Vec<_> = exits.iter().collect();
        order.sort_by(|a, c| a.0.total_cmp(&c.0));
        let top = self.pose.body_to_world(exits[4].1);
        order
            .into_iter()
            .map(|(_, q)| self.pose.body_to_world(*q))
            .find(|q| free(*q))
            .unwrap_or(top)
    }

    /// The 8 corners of the box scaled by `shrink` (1.0 = the box itself) and its centre.
    pub fn sample_points(&self, shrink: f32) -> [Vec3; 9] {
        let mut out = [self.pose.position(); 9];
        let h = self.half * shrink;
        let mut k = 1;
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    out[k] = self
                        .pose
                        .body_to_world(Vec3::new(sx * h.x, sy * h.y, sz * h.z));
                    k += 1;
                }
            }
        }
        out
    }
}

/// All actors of an episode (none by default: a hand-made scene adds its own with
/// [`Actors::park`]).
#[derive(Clone, Default)]
pub struct Actors {
    pub list: Vec<Actor>,
}

impl Actors {
    /// Spawns the episode's vehicles and pedestrians (deterministic in `rng`).
    pub fn spawn(town: &Town, rng: &mut Rng) -> Actors {
        let mut list = Vec::with_capacity(N_VEHICLES + N_PEDESTRIANS);
        match &town.network {
            Some(roads) => Self::spawn_lane_vehicles(roads, rng, &mut list),
            None => Self::spawn_grid_vehicles(town, rng, &mut list),
        }
        Self::spawn_pedestrians(town, rng, list)
    }

    /// Vehicles on a CARLA town's lane graph: on lanes that never lead into a dead end,
    /// weighted by length, at least 12 m apart.
    fn spawn_lane_vehicles(roads: &NetworkRoads, rng: &mut Rng, list: &mut Vec<Actor>) {
        let g = &roads.drive;
        let lengths: Vec<f32> = g
            .lanes
            .iter()
            .zip(&roads.endless)
            .map(|(l, &e)| {
                if e && l.path.length() > 5.0 {
                    l.path.length()
                } else {
                    0.0
                }
            })
            .collect();
        let mut tries = 0;
        while list.len() < N_VEHICLES && tries < 10_000 {
            tries += 1;
            let lane = rng.weighted(&lengths);
            let s = rng.range(2.0, lengths[lane] - 2.0);
            let (p, _) = g.lanes[lane].path.at(s);
            let p = Vec3::new(p[0], p[1], 0.0);
            if list
                .iter()
                .any(|a: &Actor| (a.pose.position() - p).length() < 12.0)
            {
                continue;
            }
            let attrs = sample_vehicle_attributes(rng);
            let motion = LaneMotion::start(g, &roads.endless, lane, s, rng);
            let mut actor = Self::make(attrs, Motion::Lane(motion));
            // placed now, so that the next vehicle keeps its distance from this one
            actor.pose = Pose4::new(p.x, p.y, actor.half.z, 0.0);
            list.push(actor);
        }
    }

    fn spawn_grid_vehicles(town: &Town, rng: &mut Rng, list: &mut Vec<Actor>) {
        let lengths: Vec<f32> = (0..town.lane_edges.len())
            .map(|e| town.edge_length(e))
            .collect();
        let mut tries = 0;
        while list.len() < N_VEHICLES && tries < 10_000 {
            tries += 1;
            let edge = rng.weighted(&lengths);
            let lane = rng.below(town.lane_edges[edge].lanes as usize) as u8;
            let s = rng.range(2.0, lengths[edge] - 2.0);
            let p = town.lane_point(edge, lane, s);
            if list
                .iter()
                .any(|a: &Actor| (a.pose.position() - p).length() < 12.0)
            {
                continue;
            }
            let attrs = sample_vehicle_attributes(rng);
            let temper = rng.range(0.8, 1.1);
            let next_edge = choose_next_edge(town, edge, rng);
            let motion = VehicleMotion {
                edge,
                lane,
                s,
                speed: 0.0,
                temper,
                next_edge,
                turn: None,
                stop_for: 0.0,
                stopped: 0.0,
            };
            list.push(Self::make(attrs, Motion::Vehicle(motion)));
        }
    }

    fn spawn_pedestrians(town: &Town, rng: &mut Rng, mut list: Vec<Actor>) -> Actors {
        let walk = &town.walk;
        let walk_edges: Vec<(usize, usize)> = (0..walk.nodes.len())
            .flat_map(|a| {
                walk.adjacency[a]
                    .iter()
                    .filter(|(_, c)| !c)
                    .map(move |&(b, _)| (a, b))
            })
            .collect();
        for _ in 0..N_PEDESTRIANS {
            let (from, to) = *rng.pick(&walk_edges);
            let seg = seg_len(walk.nodes[from], walk.nodes[to]);
            let attrs = sample_pedestrian_attributes(rng);
            let base = match attrs.age {
                Some(AgeBracket::Child) => rng.range(0.9, 1.3),
                Some(AgeBracket::Teenager) => rng.range(1.3, 1.7),
                _ => rng.range(1.15, 1.55),
            };
            let motion = PedestrianMotion {
                from,
                to,
                s: rng.range(0.0, seg),
                speed: base,
                // Walk the sidewalk's inner part, clear of the trees and poles at the curb.
                lateral: rng.range(-1.0, 1.0) * (town.style.sidewalk * 0.5 - 0.75).max(0.0),
                pause: 0.0,
                crossing: false,
            };
            list.push(Self::make(attrs, Motion::Pedestrian(motion)));
        }
        let mut actors = Actors { list };
        for i in 0..actors.list.len() {
            actors.place(town, i);
        }
        // Vehicles start at their cruise speed so that nothing is parked at t = 0.
        for a in actors.list.iter_mut() {
            let speed = match (&mut a.motion, &town.network) {
                (Motion::Vehicle(v), _) => {
                    v.speed = cruise_speed(town, v, &a.attrs);
                    v.speed
                }
                (Motion::Lane(m), Some(roads)) => {
                    m.speed = m.cruise(&roads.drive, a.attrs.kind == ActorKind::Bicycle);
                    m.speed
                }
                _ => continue,
            };
            let (s, c) = a.pose.yaw.sin_cos();
            a.velocity = Vec3::new(c * speed, s * speed, 0.0);
        }
        actors
    }

    /// Adds an actor that never moves by itself ([`Motion::Parked`]), its box of `attrs.size`
    /// centred at `pose` (z = half its height stands it on the ground); returns its index.
    pub fn park(&mut self, attrs: Attributes, pose: Pose4) -> usize {
        let mut actor = Self::make(attrs, Motion::Parked);
        actor.pose = pose;
        self.list.push(actor);
        self.list.len() - 1
    }

    /// Moves actor `i` to `pose` at once (a hand-made scene's "moved aside"), at rest.
    pub fn set_pose(&mut self, i: usize, pose: Pose4) {
        let a = &mut self.list[i];
        a.pose = pose;
        a.velocity = Vec3::ZERO;
    }

    fn make(attrs: Attributes, motion: Motion) -> Actor {
        let half = Vec3::new(
            attrs.size[0] * 0.5,
            attrs.size[1] * 0.5,
            attrs.size[2] * 0.5,
        );
        Actor {
            attrs,
            pose: Pose4::default(),
            velocity: Vec3::ZERO,
            half,
            motion,
        }
    }

    /// Recomputes an actor's pose from its motion state.
    fn place(&mut self, town: &Town, i: usize) {
        let a = &mut self.list[i];
        let (x, y, yaw) = match &a.motion {
            Motion::Vehicle(v) => vehicle_xy_yaw(town, v),
            Motion::Lane(m) => match &town.network {
                Some(roads) => m.pose(&roads.drive),
                None => return,
            },
            Motion::Pedestrian(p) => pedestrian_xy_yaw(town, p, a.pose.yaw),
            Motion::Parked => return,
        };
        a.pose = Pose4::new(x, y, a.half.z, yaw);
    }

    /// Re-draws distractors that share the target's phrase, keeping such look-alikes the
    /// exception (each keeps the phrase with probability `keep`).
    pub fn make_target_distinct(&mut self, target: usize, keep: f32, rng: &mut Rng) {
        let phrase = self.list[target].attrs.phrase();
        for i in 0..self.list.len() {
            if i == target || self.list[i].attrs.phrase() != phrase || rng.chance(keep) {
                continue;
            }
            for _ in 0..20 {
                let a = &mut self.list[i].attrs;
                if a.kind == ActorKind::Pedestrian {
                    let fresh = sample_pedestrian_attributes(rng);
                    a.age = fresh.age;
                    a.gender = fresh.gender;
                    a.size[2] = fresh.size[2];
                    self.list[i].half.z = fresh.size[2] * 0.5;
                    self.list[i].pose.z = fresh.size[2] * 0.5;
                } else {
                    a.color = paint(a.kind, rng);
                }
                if self.list[i].attrs.phrase() != phrase {
                    break;
                }
            }
        }
    }

    /// Advances every actor by `dt` seconds.
    pub fn tick(&mut self, town: &Town, dt: f32, rng: &mut Rng) {
        let snapshot: Vec<Footprint> = self.list.iter().map(Footprint::of).collect();
        for i in 0..self.list.len() {
            let before = self.list[i].pose;
            let a = &mut self.list[i];
            match &mut a.motion {
                Motion::Vehicle(v) => {
                    let gap = leader_gap(i, &snapshot);
                    drive(town, v, &a.attrs, gap, dt, rng);
                }
                Motion::Lane(m) => {
                    if let Some(roads) = &town.network {
                        let gap = leader_gap(i, &snapshot);
                        let bicycle = a.attrs.kind == ActorKind::Bicycle;
                        m.drive(&roads.drive, &roads.endless, bicycle, gap, dt, rng);
                    }
                }
                Motion::Pedestrian(p) => walk(town, p, dt, rng),
                Motion::Parked => {}
            }
            self.place(town, i);
            let a = &mut self.list[i];
            a.velocity = (a.pose.position() - before.position()) / dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spawn(name: &str, seed: u64) -> (std::sync::Arc<Town>, Actors) {
        let town = Town::get(name, crate::town::RoadSource::Procedural).unwrap();
        let mut rng = Rng::new(seed);
        let actors = Actors::spawn(&town, &mut rng);
        (town, actors)
    }

    #[test]
    fn actors_drive_and_walk_a_town_built_from_carla_s_network() {
        let town = crate::town::carla::build("Town05").unwrap();
        let mut rng = Rng::new(5);
        let mut actors = Actors::spawn(&town, &mut rng);
        assert_eq!(actors.list.len(), N_VEHICLES + N_PEDESTRIANS);
        let start: Vec<Vec3> = actors.list.iter().map(|a| a.pose.position()).collect();
        for _ in 0..400 {
            actors.tick(&town, 0.05, &mut rng);
        }
        for (a, p0) in actors.list.iter().zip(&start) {
            let moved = (a.pose.position() - *p0).length();
            assert!(a.pose.x.is_finite() && a.pose.yaw.is_finite());
            // 20 s: vehicles cover tens of metres (or wait behind others), walkers some
            let least = if a.is_vehicle() { 5.0 } else { 1.0 };
            assert!(moved > least, "{:?} moved {moved:.1} m", a.attrs.kind);
        }
    }

    #[test]
    fn spawn_counts_and_sizes() {
        let (_, actors) = spawn("Town05", 3);
        let vehicles = actors.list.iter().filter(|a| a.is_vehicle()).count();
        assert_eq!(vehicles, N_VEHICLES);
        assert_eq!(actors.list.len() - vehicles, N_PEDESTRIANS);
        for a in &actors.list {
            if a.attrs.age == Some(AgeBracket::Child) {
                assert!(a.attrs.size[2] < 1.4);
            }
            if a.attrs.age == Some(AgeBracket::Adult) {
                assert!(a.attrs.size[2] > 1.5);
            }
        }
    }

    #[test]
    fn vehicles_move_at_town_speeds_and_stay_on_roads() {
        let (town, mut actors) = spawn("Town02", 5);
        let mut rng = Rng::new(9);
        let start: Vec<Vec3> = actors.list.iter().map(|a| a.pose.position()).collect();
        for _ in 0..250 {
            actors.tick(&town, 0.04, &mut rng);
        }
        let mut moved = 0;
        for (a, s) in actors.list.iter().zip(&start) {
            if a.is_vehicle() {
                assert!(a.velocity.length() < 16.0);
                if (a.pose.position() - *s).length() > 20.0 {
                    moved += 1;
                }
                assert!(
                    !town.scene.ball_overlaps(a.pose.position(), 0.3),
                    "vehicle inside a building"
                );
            }
        }
        assert!(moved > N_VEHICLES / 2, "only {moved} vehicles moved");
    }

    #[test]
    fn pedestrians_walk() {
        let (town, mut actors) = spawn("Town10HD", 2);
        let mut rng = Rng::new(1);
        let start: Vec<Vec3> = actors.list.iter().map(|a| a.pose.position()).collect();
        for _ in 0..500 {
            actors.tick(&town, 0.04, &mut rng);
        }
        let moved = actors
            .list
            .iter()
            .zip(&start)
            .filter(|(a, s)| !a.is_vehicle() && (a.pose.position() - **s).length() > 5.0)
            .count();
        assert!(moved > N_PEDESTRIANS / 2, "{moved}");
    }

    #[test]
    fn phrases_follow_the_grammar() {
        let mut rng = Rng::new(4);
        for _ in 0..50 {
            let v = sample_vehicle_attributes(&mut rng);
            let p = v.phrase();
            assert!(
                p.ends_with(" vehicle") || p.ends_with(" bicycle") || p.ends_with(" motorcycle"),
                "{p}"
            );
            let w = sample_pedestrian_attributes(&mut rng).phrase();
            assert!(
                w.ends_with(" pedestrian") && w.split(' ').count() == 3,
                "{w}"
            );
        }
    }

    #[test]
    fn distinct_target_has_few_lookalikes() {
        let (_, mut actors) = spawn("Town03", 11);
        let target = N_VEHICLES; // the first pedestrian
        let mut rng = Rng::new(3);
        actors.make_target_distinct(target, 0.15, &mut rng);
        let phrase = actors.list[target].attrs.phrase();
        let same = actors
            .list
            .iter()
            .filter(|a| a.attrs.phrase() == phrase)
            .count()
            - 1;
        assert!(same <= 2, "{same} look-alikes of {phrase}");
    }
}
