//! How vehicles move on a CARLA town's lane graph ([`DriveGraph`]): along a lane's polyline,
//! then along a turn's path across the junction into the next lane. The speed profile is the
//! procedural grid's (`motion::drive`): a cruise speed by road class and the driver's temper,
//! slowing for turns, now and then a stop before a junction, and a gap kept to the car ahead.

use super::motion::{follow_speed, BRAKE, TURN_SPEED};
use crate::geometry::wrap_angle;
use crate::rng::Rng;
use crate::town::drive::DriveGraph;

/// Turns sharper than this (rad) are taken at [`TURN_SPEED`]; straight on counts double when
/// a driver picks the next lane.
const STRAIGHT: f32 = 0.35;
/// The length of path (m) whose chord gives a vehicle's heading.
const HEADING_CHORD: f32 = 3.0;

/// A vehicle's place on the lane graph.
#[derive(Clone, Debug)]
pub struct LaneMotion {
    /// Index into [`DriveGraph::lanes`].
    pub lane: usize,
    /// Arc length along the lane, or along the turn while `on_turn`.
    pub s: f32,
    pub speed: f32,
    /// Multiplies the road's nominal speed: some drivers are slow, some are fast.
    pub temper: f32,
    /// The turn taken at the end of the lane (an index into its `turns`).
    pub next: usize,
    pub on_turn: bool,
    /// Whether the vehicle will stop before the end of this lane, and for how long (s).
    pub stop_for: f32,
    stopped: f32,
}

/// The next turn out of `lane`, among those into `endless` lanes; straight on weighs double.
pub fn choose_turn(g: &DriveGraph, endless: &[bool], lane: usize, rng: &mut Rng) -> usize {
    let turns = &g.lanes[lane].turns;
    let options: Vec<usize> = (0..turns.len()).filter(|&k| endless[turns[k].to]).collect();
    let weights: Vec<f32> = options
        .iter()
        .map(|&k| {
            if turns[k].angle.abs() < STRAIGHT {
                2.0
            } else {
                1.0
            }
        })
        .collect();
    // An endless lane has a turn into an endless lane (DriveGraph::endless).
    options[rng.weighted(&weights)]
}

impl LaneMotion {
    /// A vehicle at `s` along `lane` (an endless one), at its cruise speed.
    pub fn start(g: &DriveGraph, endless: &[bool], lane: usize, s: f32, rng: &mut Rng) -> Self {
        let temper = rng.range(0.8, 1.1);
        let mut m = LaneMotion {
            lane,
            s,
            speed: 0.0,
            temper,
            next: choose_turn(g, endless, lane, rng),
            on_turn: false,
            stop_for: 0.0,
            stopped: 0.0,
        };
        m.speed = m.cruise(g, false);
        m
    }

    /// Position and heading (x, y, yaw). The heading is that of the chord over
    /// [`HEADING_CHORD`] metres of the way around the vehicle, across the joins of lanes and
    /// turns, so that it turns smoothly through the kinks of netconvert's polylines (up to 47
    /// degrees where Town06's highway lanes merge, 60 where a rural turn leaves its lane).
    pub fn pose(&self, g: &DriveGraph) -> (f32, f32, f32) {
        let lane = &g.lanes[self.lane];
        let turn = &lane.turns[self.next];
        let path = if self.on_turn { &turn.path } else { &lane.path };
        let (p, heading) = path.at(self.s);
        let half = 0.5 * HEADING_CHORD;
        // the way behind: the lane before the turn (the turn before a lane is not kept)
        let behind = if self.on_turn && self.s < half {
            lane.path.at(lane.path.length() + self.s - half).0
        } else {
            path.at(self.s - half).0
        };
        // the way ahead: into the turn, or into the next lane
        let over = self.s + half - path.length();
        let ahead = match (over > 0.0, self.on_turn) {
            (true, false) => turn.path.at(over).0,
            (true, true) => g.lanes[turn.to].path.at(over).0,
            (false, _) => path.at(self.s + half).0,
        };
        let chord = [ahead[0] - behind[0], ahead[1] - behind[1]];
        let yaw = if chord[0].hypot(chord[1]) > 0.5 {
            chord[1].atan2(chord[0])
        } else {
            heading
        };
        (p[0], p[1], yaw)
    }

    /// The speed this driver keeps on the current road (bicycles at most 6 m/s).
    pub fn cruise(&self, g: &DriveGraph, bicycle: bool) -> f32 {
        let (lo, hi) = g.lanes[self.lane].class.speed_range();
        let nominal = 0.5 * (lo + hi) * self.temper;
        if bicycle {
            nominal.min(6.0)
        } else {
            nominal
        }
    }

    /// One step of `dt` seconds with `gap` metres free ahead.
    pub fn drive(
        &mut self,
        g: &DriveGraph,
        endless: &[bool],
        bicycle: bool,
        gap: f32,
        dt: f32,
        rng: &mut Rng,
    ) {
        let accel = if bicycle { 1.5 } else { 2.5 };
        let lane = &g.lanes[self.lane];
        let mut target = self.cruise(g, bicycle);
        if self.on_turn {
            if lane.turns[self.next].angle.abs() >= STRAIGHT {
                target = target.min(TURN_SPEED);
            }
        } else {
            let to_end = (lane.path.length() - self.s).max(0.0);
            if lane.turns[self.next].angle.abs() >= STRAIGHT {
                target = target.min((TURN_SPEED * TURN_SPEED + BRAKE * to_end).sqrt());
            }
            if self.stop_for > 0.0 {
                target = target.min((BRAKE * (to_end - 1.0).max(0.0)).sqrt());
                if to_end < 3.0 && self.speed < 0.3 {
                    self.stopped += dt;
                    if self.stopped >= self.stop_for {
                        self.stop_for = 0.0;
                        self.stopped = 0.0;
                    }
                }
            }
        }
        self.speed = follow_speed(self.speed, target, gap, accel, dt);
        let mut ds = self.speed * dt;
        while ds > 0.0 {
            let lane = &g.lanes[self.lane];
            let length = if self.on_turn {
                lane.turns[self.next].path.length()
            } else {
                lane.path.length()
            };
            if self.s + ds < length {
                self.s += ds;
                break;
            }
            ds -= (length - self.s).max(0.0);
            self.s = 0.0;
            if self.on_turn {
                self.lane = lane.turns[self.next].to;
                self.on_turn = false;
                self.next = choose_turn(g, endless, self.lane, rng);
                // now and then a driver stops before the next junction for a moment
                if rng.chance(0.2) {
                    self.stop_for = rng.range(1.0, 3.0);
                }
            } else {
                self.on_turn = true;
            }
        }
    }

    /// The heading's change since `yaw` (rad, wrapped), for checks of smooth driving.
    pub fn turned_since(&self, g: &DriveGraph, yaw: f32) -> f32 {
        wrap_angle(self.pose(g).2 - yaw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::network::RoadNetwork;
    use crate::town::{RoadClass, ALL_TOWNS};

    #[test]
    fn vehicles_drive_every_town_for_minutes_without_stalling_or_jumping() {
        for name in ALL_TOWNS {
            let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
            let net = RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
            let g = DriveGraph::new(&net, name == "Town07");
            let endless = g.endless();
            let mut rng = Rng::stream(7, name);
            let mut starts: Vec<usize> = (0..g.lanes.len())
                .filter(|&l| endless[l])
                .step_by(7)
                .take(11)
                .collect();
            // and one on a highway, where the town has one
            let highway =
                (0..g.lanes.len()).find(|&l| endless[l] && g.lanes[l].class == RoadClass::Highway);
            starts.extend(highway);
            let mut fastest = 0.0f32;
            for &lane in &starts {
                let mut m = LaneMotion::start(&g, &endless, lane, 0.0, &mut rng);
                let (mut x, mut y, mut yaw) = m.pose(&g);
                let mut travelled = 0.0;
                for _ in 0..2400 {
                    // 2 minutes at 20 Hz, nothing ahead
                    m.drive(&g, &endless, false, f32::INFINITY, 0.05, &mut rng);
                    let (nx, ny, nyaw) = m.pose(&g);
                    let step = ((nx - x).powi(2) + (ny - y).powi(2)).sqrt();
                    // no jumps: a step is the speed's worth, give or take a corner cut
                    assert!(
                        step <= m.speed * 0.05 + 0.05,
                        "{name}: a jump of {step:.2} m"
                    );
                    assert!(
                        m.turned_since(&g, yaw).abs() < 0.8,
                        "{name}: the heading jumped by {:.2} rad in a tick on lane {}",
                        m.turned_since(&g, yaw),
                        net.lanes[g.lanes[m.lane].lane].id
                    );
                    travelled += step;
                    fastest = fastest.max(m.speed);
                    (x, y, yaw) = (nx, ny, nyaw);
                }
                assert!(
                    travelled > 400.0,
                    "{name}: only {travelled:.0} m in 2 minutes"
                );
            }
            assert!(
                highway.is_none() || fastest > 18.0,
                "{name}: at most {fastest:.1} m/s"
            );
        }
    }

    #[test]
    fn a_vehicle_stops_behind_the_car_ahead() {
        let path = format!("{}/maps/Town02.net.xml", env!("CARGO_MANIFEST_DIR"));
        let net = RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let g = DriveGraph::new(&net, false);
        let endless = g.endless();
        let mut rng = Rng::stream(1, "follow");
        let mut m = LaneMotion::start(&g, &endless, 0, 0.0, &mut rng);
        for _ in 0..200 {
            m.drive(&g, &endless, false, 2.0, 0.05, &mut rng);
        }
        assert_eq!(m.speed, 0.0);
    }
}
