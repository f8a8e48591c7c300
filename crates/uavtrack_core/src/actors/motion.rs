//! How actors move: vehicles along lanes (speed profiles, turns through junctions on Bezier
//! paths, car following, occasional stops) and pedestrians along the walk graph (crossings,
//! pauses, turns).

use super::{Actor, ActorKind, Attributes};
use crate::geometry::{wrap_angle, Vec3};
use crate::rng::Rng;
use crate::town::Town;

/// A turn through a junction: a quadratic Bezier from the end of one lane to the start of the next.
#[derive(Clone, Debug)]
pub(super) struct Turn {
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
    pub(super) temper: f32,
    pub(super) next_edge: usize,
    pub(super) turn: Option<Turn>,
    /// Whether the vehicle will stop at the end of this edge, and for how long (s).
    pub(super) stop_for: f32,
    pub(super) stopped: f32,
}

#[derive(Clone, Debug)]
pub struct PedestrianMotion {
    pub from: usize,
    pub to: usize,
    pub s: f32,
    pub speed: f32,
    pub(super) lateral: f32,
    pub(super) pause: f32,
    pub(super) crossing: bool,
}

pub(super) fn choose_next_edge(town: &Town, edge: usize, rng: &mut Rng) -> usize {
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

pub(super) fn seg_len(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
        .sqrt()
        .max(1e-3)
}

pub(super) fn vehicle_xy_yaw(town: &Town, v: &VehicleMotion) -> (f32, f32, f32) {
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

pub(super) fn pedestrian_xy_yaw(
    town: &Town,
    p: &PedestrianMotion,
    yaw_before: f32,
) -> (f32, f32, f32) {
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

pub(super) fn cruise_speed(town: &Town, v: &VehicleMotion, attrs: &Attributes) -> f32 {
    let (lo, hi) = town.edge_class(v.edge).speed_range();
    let nominal = (lo + hi) * 0.5 * v.temper;
    match attrs.kind {
        ActorKind::Bicycle => nominal.min(6.0),
        _ => nominal,
    }
}

/// What car following needs of an actor, computed once per tick.
pub(super) struct Footprint {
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
    pub(super) fn of(a: &Actor) -> Self {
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
pub(super) fn leader_gap(i: usize, snapshot: &[Footprint]) -> f32 {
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

/// Vehicles take sharp turns at this speed (m/s) and brake at [`BRAKE`] (m/s^2), on either
/// road source.
pub(super) const TURN_SPEED: f32 = 6.0;
pub(super) const BRAKE: f32 = 6.0;

/// A vehicle's speed after `dt` toward `target`: accelerating at `accel`, braking at
/// [`BRAKE`], and never closer than a standstill distance of 3 m and a 1 s headway to whatever
/// is `gap` metres ahead.
pub(super) fn follow_speed(speed: f32, target: f32, gap: f32, accel: f32, dt: f32) -> f32 {
    let target = target.min(((gap - 3.0) / 1.0).max(0.0));
    if target > speed {
        (speed + accel * dt).min(target)
    } else {
        (speed - BRAKE * dt).max(target)
    }
}

pub(super) fn drive(
    town: &Town,
    v: &mut VehicleMotion,
    attrs: &Attributes,
    gap: f32,
    dt: f32,
    rng: &mut Rng,
) {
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
    v.speed = follow_speed(v.speed, target, gap, accel, dt);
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

pub(super) fn walk(town: &Town, p: &mut PedestrianMotion, dt: f32, rng: &mut Rng) {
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
