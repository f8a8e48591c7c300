//! Vehicles and pedestrians: their attributes (from which instructions are phrased) and their
//! motion (lane following with speed profiles and car following; walking, crossing, pausing),
//! held as rapier kinematic bodies.

use crate::colors::{color_name, CAR_PAINTS};
use crate::geometry::{wrap_angle, Pose4, Vec3};
use crate::rng::Rng;
use crate::town::Town;
use rapier3d::math::{Pose, Rot3};
use rapier3d::prelude::{RigidBodyBuilder, RigidBodyHandle, RigidBodySet};
use serde::{Deserialize, Serialize};

pub const N_VEHICLES: usize = 30;
pub const N_PEDESTRIANS: usize = 20;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum TargetType {
    Vehicle,
    Pedestrian,
}

impl TargetType {
    pub fn as_str(self) -> &'static str {
        match self {
            TargetType::Vehicle => "vehicle",
            TargetType::Pedestrian => "pedestrian",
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

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgeBracket {
    Adult,
    Teenager,
    Child,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Gender {
    Male,
    Female,
}

/// What an actor looks like; its instruction phrase derives from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attributes {
    pub kind: ActorKind,
    /// Body paint for vehicles, shirt for pedestrians.
    pub color: [u8; 3],
    /// Trousers / skirt for pedestrians, rider's clothing for two-wheelers.
    pub secondary: [u8; 3],
    pub age: Option<AgeBracket>,
    pub gender: Option<Gender>,
    /// Length, width, height in metres.
    pub size: [f32; 3],
    /// A model name (sedan, suv, ...), for people and the renderer.
    pub model: String,
}

impl Attributes {
    /// The attribute phrase of the instruction grammar ("red bicycle", "child female pedestrian").
    pub fn phrase(&self) -> String {
        match self.kind {
            ActorKind::Car => format!("{} vehicle", color_name(self.color)),
            ActorKind::Bicycle | ActorKind::Motorcycle => {
                format!("{} {}", color_name(self.color), self.kind.as_str())
            }
            ActorKind::Pedestrian => {
                let age = match self.age.unwrap_or(AgeBracket::Adult) {
                    AgeBracket::Adult => "adult",
                    AgeBracket::Teenager => "teenager",
                    AgeBracket::Child => "child",
                };
                let gender = match self.gender.unwrap_or(Gender::Male) {
                    Gender::Male => "male",
                    Gender::Female => "female",
                };
                format!("{age} {gender} pedestrian")
            }
        }
    }

    /// The plain phrase of the actor's type ("vehicle" / "pedestrian").
    pub fn generic_phrase(&self) -> &'static str {
        self.kind.target_type().as_str()
    }

    pub fn color_name(&self) -> Option<&'static str> {
        (self.kind != ActorKind::Pedestrian).then(|| color_name(self.color))
    }
}

const CAR_MODELS: [(&str, [f32; 3]); 5] = [
    ("sedan", [4.6, 1.8, 1.45]),
    ("hatchback", [4.0, 1.75, 1.5]),
    ("suv", [4.8, 1.95, 1.8]),
    ("van", [5.1, 2.0, 2.1]),
    ("coupe", [4.4, 1.8, 1.3]),
];
const CLOTHES: [[u8; 3]; 12] = [
    [200, 40, 40],
    [40, 70, 160],
    [240, 240, 235],
    [30, 30, 35],
    [60, 130, 70],
    [230, 200, 60],
    [120, 80, 150],
    [220, 120, 60],
    [110, 110, 115],
    [150, 100, 70],
    [70, 160, 190],
    [230, 150, 170],
];

fn paint(rng: &mut Rng) -> [u8; 3] {
    let weights: Vec<f32> = CAR_PAINTS.iter().map(|p| p.1).collect();
    CAR_PAINTS[rng.weighted(&weights)].0
}

pub fn sample_vehicle_attributes(rng: &mut Rng) -> Attributes {
    let kind = match rng.weighted(&[0.7, 0.15, 0.15]) {
        0 => ActorKind::Car,
        1 => ActorKind::Bicycle,
        _ => ActorKind::Motorcycle,
    };
    let (model, size) = match kind {
        ActorKind::Car => {
            let (m, s) = *rng.pick(&CAR_MODELS);
            (m, s)
        }
        ActorKind::Bicycle => ("bicycle", [1.8, 0.6, 1.75]),
        _ => ("motorcycle", [2.1, 0.8, 1.5]),
    };
    Attributes {
        kind,
        color: paint(rng),
        secondary: *rng.pick(&CLOTHES),
        age: None,
        gender: None,
        size,
        model: model.to_string(),
    }
}

pub fn sample_pedestrian_attributes(rng: &mut Rng) -> Attributes {
    let age = match rng.weighted(&[0.6, 0.2, 0.2]) {
        0 => AgeBracket::Adult,
        1 => AgeBracket::Teenager,
        _ => AgeBracket::Child,
    };
    let gender = if rng.chance(0.5) {
        Gender::Male
    } else {
        Gender::Female
    };
    let height = match (age, gender) {
        (AgeBracket::Adult, Gender::Male) => rng.range(1.70, 1.88),
        (AgeBracket::Adult, Gender::Female) => rng.range(1.58, 1.74),
        (AgeBracket::Teenager, _) => rng.range(1.45, 1.70),
        (AgeBracket::Child, _) => rng.range(1.00, 1.35),
    };
    let width = 0.5 * height / 1.75 + 0.1;
    Attributes {
        kind: ActorKind::Pedestrian,
        color: *rng.pick(&CLOTHES),
        secondary: *rng.pick(&CLOTHES),
        age: Some(age),
        gender: Some(gender),
        size: [0.35 * height / 1.75 + 0.1, width, height],
        model: "walker".to_string(),
    }
}

/// A turn through a junction: a quadratic Bezier from the end of one lane to the start of the next.
#[derive(Clone, Debug)]
struct Turn {
    p: [[f32; 2]; 3],
    t: f32,
    length: f32,
}

impl Turn {
    fn new(p0: Vec3, p2: Vec3, d0: [f32; 2], d1: [f32; 2]) -> Self {
        let cross = d0[0] * d1[1] - d0[1] * d1[0];
        let p1 = if cross.abs() < 1e-3 {
            [(p0.x + p2.x) * 0.5, (p0.y + p2.y) * 0.5]
        } else {
            // Intersection of the incoming and outgoing lane lines.
            let w = [p2.x - p0.x, p2.y - p0.y];
            let t = (w[0] * d1[1] - w[1] * d1[0]) / cross;
            [p0.x + d0[0] * t, p0.y + d0[1] * t]
        };
        let p = [[p0.x, p0.y], p1, [p2.x, p2.y]];
        let mut length = 0.0;
        let mut prev = p[0];
        for k in 1..=8 {
            let q = bezier(&p, k as f32 / 8.0);
            length += ((q[0] - prev[0]).powi(2) + (q[1] - prev[1]).powi(2)).sqrt();
            prev = q;
        }
        Self {
            p,
            t: 0.0,
            length: length.max(0.5),
        }
    }
}

fn bezier(p: &[[f32; 2]; 3], t: f32) -> [f32; 2] {
    let u = 1.0 - t;
    [
        u * u * p[0][0] + 2.0 * u * t * p[1][0] + t * t * p[2][0],
        u * u * p[0][1] + 2.0 * u * t * p[1][1] + t * t * p[2][1],
    ]
}

fn bezier_tangent(p: &[[f32; 2]; 3], t: f32) -> [f32; 2] {
    let u = 1.0 - t;
    [
        2.0 * u * (p[1][0] - p[0][0]) + 2.0 * t * (p[2][0] - p[1][0]),
        2.0 * u * (p[1][1] - p[0][1]) + 2.0 * t * (p[2][1] - p[1][1]),
    ]
}

#[derive(Clone, Debug)]
pub struct VehicleMotion {
    pub edge: usize,
    pub lane: u8,
    pub s: f32,
    pub speed: f32,
    /// Multiplies the road's nominal speed: some drivers are slow, some are fast.
    temper: f32,
    next_edge: usize,
    turn: Option<Turn>,
    /// Whether the vehicle will stop at the end of this edge, and for how long (s).
    stop_for: f32,
    stopped: f32,
}

#[derive(Clone, Debug)]
pub struct PedestrianMotion {
    pub from: usize,
    pub to: usize,
    pub s: f32,
    pub speed: f32,
    lateral: f32,
    pause: f32,
    crossing: bool,
}

#[derive(Clone, Debug)]
pub enum Motion {
    Vehicle(VehicleMotion),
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
    pub body: RigidBodyHandle,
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

/// All actors of an episode and their kinematic bodies.
#[derive(Clone)]
pub struct Actors {
    pub list: Vec<Actor>,
    pub bodies: RigidBodySet,
}

fn choose_next_edge(town: &Town, edge: usize, rng: &mut Rng) -> usize {
    let e = &town.lane_edges[edge];
    let options: Vec<usize> = town.out_edges[e.to]
        .iter()
        .copied()
        .filter(|&o| town.lane_edges[o].to != e.from)
        .collect();
    if options.is_empty() {
        return town.out_edges[e.to][0];
    }
    // Going straight is twice as likely as each turn.
    let weights: Vec<f32> = options
        .iter()
        .map(|&o| {
            let d = town.lane_edges[o].dir;
            if d[0] * e.dir[0] + d[1] * e.dir[1] > 0.9 {
                2.0
            } else {
                1.0
            }
        })
        .collect();
    options[rng.weighted(&weights)]
}

impl Actors {
    /// Spawns the episode's vehicles and pedestrians (deterministic in `rng`).
    pub fn spawn(town: &Town, rng: &mut Rng) -> Actors {
        let mut bodies = RigidBodySet::new();
        let mut list = Vec::with_capacity(N_VEHICLES + N_PEDESTRIANS);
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
            list.push(Self::make(&mut bodies, attrs, Motion::Vehicle(motion)));
        }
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
            list.push(Self::make(&mut bodies, attrs, Motion::Pedestrian(motion)));
        }
        let mut actors = Actors { list, bodies };
        for i in 0..actors.list.len() {
            actors.place(town, i);
        }
        // Vehicles start at their cruise speed so that nothing is parked at t = 0.
        for a in actors.list.iter_mut() {
            if let Motion::Vehicle(v) = &mut a.motion {
                v.speed = cruise_speed(town, v, &a.attrs);
                let (s, c) = a.pose.yaw.sin_cos();
                a.velocity = Vec3::new(c * v.speed, s * v.speed, 0.0);
            }
        }
        actors.sync_bodies();
        actors
    }

    fn make(bodies: &mut RigidBodySet, attrs: Attributes, motion: Motion) -> Actor {
        let half = Vec3::new(
            attrs.size[0] * 0.5,
            attrs.size[1] * 0.5,
            attrs.size[2] * 0.5,
        );
        let body = bodies.insert(RigidBodyBuilder::kinematic_position_based().build());
        Actor {
            attrs,
            pose: Pose4::default(),
            velocity: Vec3::ZERO,
            half,
            motion,
            body,
        }
    }

    /// Recomputes an actor's pose from its motion state.
    fn place(&mut self, town: &Town, i: usize) {
        let a = &mut self.list[i];
        let (x, y, yaw) = match &a.motion {
            Motion::Vehicle(v) => vehicle_xy_yaw(town, v),
            Motion::Pedestrian(p) => pedestrian_xy_yaw(town, p, a.pose.yaw),
            Motion::Parked => return,
        };
        a.pose = Pose4::new(x, y, a.half.z, yaw);
    }

    fn sync_bodies(&mut self) {
        for a in &self.list {
            if let Some(b) = self.bodies.get_mut(a.body) {
                let pose = Pose::from_parts(a.pose.position(), Rot3::from_rotation_z(a.pose.yaw));
                b.set_next_kinematic_position(pose);
                b.set_position(pose, false);
                b.set_linvel(a.velocity, false);
            }
        }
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
                    a.color = paint(rng);
                }
                if self.list[i].attrs.phrase() != phrase {
                    break;
                }
            }
        }
        self.sync_bodies();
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
                Motion::Pedestrian(p) => walk(town, p, dt, rng),
                Motion::Parked => {}
            }
            self.place(town, i);
            let a = &mut self.list[i];
            a.velocity = (a.pose.position() - before.position()) / dt;
        }
        self.sync_bodies();
    }
}

fn seg_len(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
        .sqrt()
        .max(1e-3)
}

fn vehicle_xy_yaw(town: &Town, v: &VehicleMotion) -> (f32, f32, f32) {
    if let Some(turn) = &v.turn {
        let q = bezier(&turn.p, turn.t);
        let d = bezier_tangent(&turn.p, turn.t);
        (q[0], q[1], d[1].atan2(d[0]))
    } else {
        let p = town.lane_point(v.edge, v.lane, v.s);
        let d = town.lane_edges[v.edge].dir;
        (p.x, p.y, d[1].atan2(d[0]))
    }
}

fn pedestrian_xy_yaw(town: &Town, p: &PedestrianMotion, yaw_before: f32) -> (f32, f32, f32) {
    let a = town.walk.nodes[p.from];
    let b = town.walk.nodes[p.to];
    let len = seg_len(a, b);
    let d = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
    let lat = if p.crossing {
        p.lateral * 0.5
    } else {
        p.lateral
    };
    let x = a[0] + d[0] * p.s - d[1] * lat;
    let y = a[1] + d[1] * p.s + d[0] * lat;
    let heading = d[1].atan2(d[0]);
    // People turn at a finite rate when they change direction.
    let max_turn = 0.15;
    let yaw = yaw_before + wrap_angle(heading - yaw_before).clamp(-max_turn, max_turn);
    (x, y, wrap_angle(yaw))
}

fn cruise_speed(town: &Town, v: &VehicleMotion, attrs: &Attributes) -> f32 {
    let (lo, hi) = town.edge_class(v.edge).speed_range();
    let nominal = (lo + hi) * 0.5 * v.temper;
    match attrs.kind {
        ActorKind::Bicycle => nominal.min(6.0),
        _ => nominal,
    }
}

/// What car following needs of an actor, computed once per tick.
struct Footprint {
    x: f32,
    y: f32,
    /// Heading as a unit vector.
    c: f32,
    s: f32,
    half_length: f32,
    half_width: f32,
    vehicle: bool,
}

impl Footprint {
    fn of(a: &Actor) -> Self {
        let (s, c) = a.pose.yaw.sin_cos();
        Self {
            x: a.pose.x,
            y: a.pose.y,
            c,
            s,
            half_length: a.half.x,
            half_width: a.half.y,
            vehicle: a.is_vehicle(),
        }
    }
}

/// Free distance ahead of vehicle `i` to the nearest actor in its corridor (same-direction
/// traffic and any pedestrian), or infinity.
fn leader_gap(i: usize, snapshot: &[Footprint]) -> f32 {
    const LOOKAHEAD: f32 = 60.0;
    let me = &snapshot[i];
    let mut gap = f32::INFINITY;
    for (j, o) in snapshot.iter().enumerate() {
        let (dx, dy) = (o.x - me.x, o.y - me.y);
        if j == i || dx * dx + dy * dy > LOOKAHEAD * LOOKAHEAD {
            continue;
        }
        // Oncoming and crossing traffic is not followed (cos of the heading difference < 0.5).
        if o.vehicle && o.c * me.c + o.s * me.s < 0.5 {
            continue;
        }
        let ahead = me.c * dx + me.s * dy;
        let side = -me.s * dx + me.c * dy;
        let reach = o.half_length.max(o.half_width);
        if ahead > 0.0 && side.abs() < me.half_width + reach + 0.4 {
            gap = gap.min(ahead - me.half_length - reach);
        }
    }
    gap
}

fn drive(town: &Town, v: &mut VehicleMotion, attrs: &Attributes, gap: f32, dt: f32, rng: &mut Rng) {
    const TURN_SPEED: f32 = 6.0;
    const BRAKE: f32 = 6.0;
    let accel = if attrs.kind == ActorKind::Bicycle {
        1.5
    } else {
        2.5
    };
    let cruise = cruise_speed(town, v, attrs);
    let mut target = cruise;
    let edge_len = town.edge_length(v.edge);
    if v.turn.is_some() {
        target = target.min(TURN_SPEED);
    } else {
        let to_end = (edge_len - v.s).max(0.0);
        let turning = {
            let d0 = town.lane_edges[v.edge].dir;
            let d1 = town.lane_edges[v.next_edge].dir;
            d0[0] * d1[0] + d0[1] * d1[1] < 0.9
        };
        if turning {
            target = target.min((TURN_SPEED * TURN_SPEED + 2.0 * BRAKE * 0.5 * to_end).sqrt());
        }
        if v.stop_for > 0.0 {
            target = target.min((2.0 * BRAKE * 0.5 * (to_end - 1.0).max(0.0)).sqrt());
            if to_end < 3.0 && v.speed < 0.3 {
                v.stopped += dt;
                if v.stopped >= v.stop_for {
                    v.stop_for = 0.0;
                    v.stopped = 0.0;
                }
            }
        }
    }
    // Keep a standstill distance of 3 m and a 1 s headway to whatever is ahead.
    target = target.min(((gap - 3.0) / 1.0).max(0.0));
    v.speed = if target > v.speed {
        (v.speed + accel * dt).min(target)
    } else {
        (v.speed - BRAKE * dt).max(target)
    };
    let mut ds = v.speed * dt;
    while ds > 0.0 {
        if let Some(turn) = &mut v.turn {
            let remaining = (1.0 - turn.t) * turn.length;
            if ds < remaining {
                turn.t += ds / turn.length;
                ds = 0.0;
            } else {
                ds -= remaining;
                v.turn = None;
                v.edge = v.next_edge;
                v.lane = v.lane.min(town.lane_edges[v.edge].lanes - 1);
                v.s = 0.0;
                v.next_edge = choose_next_edge(town, v.edge, rng);
                // Now and then a driver stops at the next junction for a moment.
                if rng.chance(0.2) {
                    v.stop_for = rng.range(1.0, 3.0);
                }
            }
        } else {
            let len = town.edge_length(v.edge);
            if v.s + ds < len {
                v.s += ds;
                ds = 0.0;
            } else {
                ds -= len - v.s;
                let next_lane = v.lane.min(town.lane_edges[v.next_edge].lanes - 1);
                let p0 = town.lane_point(v.edge, v.lane, len);
                let p2 = town.lane_point(v.next_edge, next_lane, 0.0);
                v.turn = Some(Turn::new(
                    p0,
                    p2,
                    town.lane_edges[v.edge].dir,
                    town.lane_edges[v.next_edge].dir,
                ));
                v.s = len;
            }
        }
    }
}

fn walk(town: &Town, p: &mut PedestrianMotion, dt: f32, rng: &mut Rng) {
    if p.pause > 0.0 {
        p.pause -= dt;
        return;
    }
    let g = &town.walk;
    let mut ds = p.speed * dt;
    while ds > 0.0 {
        let len = seg_len(g.nodes[p.from], g.nodes[p.to]);
        if p.s + ds < len {
            p.s += ds;
            return;
        }
        ds -= len - p.s;
        // Arrived at a corner: maybe pause, then pick where to go (rarely back).
        let options: Vec<(usize, bool)> = g.adjacency[p.to]
            .iter()
            .copied()
            .filter(|(n, _)| *n != p.from)
            .collect();
        let (next, crossing) = if options.is_empty() || rng.chance(0.03) {
            (p.from, p.crossing)
        } else {
            *rng.pick(&options)
        };
        p.from = p.to;
        p.to = next;
        p.s = 0.0;
        p.crossing = crossing;
        if rng.chance(0.1) {
            p.pause = rng.range(0.5, 2.5);
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spawn(name: &str, seed: u64) -> (std::sync::Arc<Town>, Actors) {
        let town = Town::get(name).unwrap();
        let mut rng = Rng::new(seed);
        let actors = Actors::spawn(&town, &mut rng);
        (town, actors)
    }

    #[test]
    fn spawn_counts_and_sizes() {
        let (_, actors) = spawn("Town05", 3);
        let vehicles = actors.list.iter().filter(|a| a.is_vehicle()).count();
        assert_eq!(vehicles, N_VEHICLES);
        assert_eq!(actors.list.len() - vehicles, N_PEDESTRIANS);
        assert_eq!(actors.bodies.len(), actors.list.len());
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
