//! The vehicles' road graph of a CARLA network: each driving lane between two junctions as a
//! polyline, and for each the lanes it leads to, with the path across the junction that
//! CARLA's map gives (SUMO's internal lanes, joined).

use super::network::{LaneKind, RoadNetwork};
use super::RoadClass;

/// A polyline with its cumulative lengths, walked by arc length.
#[derive(Clone, Debug)]
pub struct Polyline {
    pub points: Vec<[f32; 2]>,
    /// `cum[i]` is the length from the first point to point `i`.
    cum: Vec<f32>,
}

impl Polyline {
    /// A polyline through `points`, repeated points dropped (netconvert leaves some).
    pub fn new(points: impl IntoIterator<Item = [f32; 2]>) -> Polyline {
        let mut kept: Vec<[f32; 2]> = Vec::new();
        let mut cum = Vec::new();
        for p in points {
            match kept.last() {
                None => cum.push(0.0),
                Some(q) => {
                    let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
                    if d < 1e-3 {
                        continue;
                    }
                    cum.push(cum.last().copied().unwrap_or(0.0) + d);
                }
            }
            kept.push(p);
        }
        Polyline { points: kept, cum }
    }

    pub fn length(&self) -> f32 {
        self.cum.last().copied().unwrap_or(0.0)
    }

    /// The point at arc length `s` (clamped to the polyline) and the heading there (rad, from
    /// +x towards +y). A polyline of one point has heading 0.
    pub fn at(&self, s: f32) -> ([f32; 2], f32) {
        let n = self.points.len();
        if n < 2 {
            return (self.points.first().copied().unwrap_or([0.0, 0.0]), 0.0);
        }
        let s = s.clamp(0.0, self.length());
        // the segment [i, i + 1] that holds s
        let i = self.cum.partition_point(|&c| c <= s).clamp(1, n - 1) - 1;
        let (a, b) = (self.points[i], self.points[i + 1]);
        let t = (s - self.cum[i]) / (self.cum[i + 1] - self.cum[i]);
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        (p, (b[1] - a[1]).atan2(b[0] - a[0]))
    }
}

/// Where a lane leads: the next lane and the path across the junction to its start.
#[derive(Clone, Debug)]
pub struct Turn {
    /// Index into [`DriveGraph::lanes`].
    pub to: usize,
    pub path: Polyline,
    /// The change of heading from the end of this lane to the start of the next (rad, in
    /// (-pi, pi], left positive): near 0 for straight on.
    pub angle: f32,
}

/// A lane that vehicles drive, between two junctions.
#[derive(Clone, Debug)]
pub struct DriveLane {
    /// Index into [`RoadNetwork::lanes`].
    pub lane: usize,
    pub path: Polyline,
    pub width: f32,
    /// The speed limit (m/s) the file gives: netconvert's default of 13.89 for every lane of
    /// CARLA's eight towns, which carry no limits of their own.
    pub speed: f32,
    /// The road's class by its driving lanes per direction ([`road_class`]), which sets the
    /// vehicles' speeds as in the procedural towns.
    pub class: RoadClass,
    pub turns: Vec<Turn>,
}

/// A road's class from its driving lanes in one direction: 1 local, 2-3 arterial (Town10HD's
/// downtown, Town05's ring), 4 or more highway (Town04's loop, Town06's highways). A rural
/// town's local roads are rural ones.
pub fn road_class(lanes: usize, rural: bool) -> RoadClass {
    match lanes {
        0 | 1 if rural => RoadClass::Rural,
        0 | 1 => RoadClass::Local,
        2 | 3 => RoadClass::Arterial,
        _ => RoadClass::Highway,
    }
}

/// The driving lanes of a network and the turns between them.
#[derive(Clone, Debug)]
pub struct DriveGraph {
    pub lanes: Vec<DriveLane>,
}

fn wrap(angle: f32) -> f32 {
    let a = angle.rem_euclid(std::f32::consts::TAU);
    if a > std::f32::consts::PI {
        a - std::f32::consts::TAU
    } else {
        a
    }
}

/// Turns sharper than this (rad) are U-turns: netconvert's turnarounds at dead ends, some a
/// few centimetres long, are left out (their lanes become dead ends, see
/// [`DriveGraph::endless`]).
const U_TURN: f32 = 2.5;

/// Lanes shorter than this (m) are folded into the turns through them.
const STUB: f32 = 1.0;

/// The graph without its stub lanes: netconvert leaves lanes of a few decimetres between
/// lane sections (Town03 has some 0.20 m long, pointing against the traffic), whose heading
/// means nothing. Each turn into a stub is replaced by turns past it into the stub's
/// successors, along the turn's path, the stub's and the next turn's.
fn contract_stubs(mut lanes: Vec<DriveLane>) -> DriveGraph {
    let stub: Vec<bool> = lanes.iter().map(|l| l.path.length() < STUB).collect();
    for _ in 0..8 {
        let mut changed = false;
        for v in 0..lanes.len() {
            if stub[v] || !lanes[v].turns.iter().any(|t| stub[t.to]) {
                continue;
            }
            let out = lanes[v].path.at(f32::INFINITY).1;
            let mut turns = Vec::new();
            for t in std::mem::take(&mut lanes[v].turns) {
                if !stub[t.to] {
                    turns.push(t);
                    continue;
                }
                for next in &lanes[t.to].turns {
                    // past the stub: this turn without its end, the next without its start
                    let (a, b) = (&t.path.points, &next.path.points);
                    let points = a[..a.len().saturating_sub(1).max(1)]
                        .iter()
                        .chain(&b[1.min(b.len() - 1)..]);
                    let into = lanes[next.to].path.at(0.0).1;
                    turns.push(Turn {
                        to: next.to,
                        path: Polyline::new(points.copied()),
                        angle: wrap(into - out),
                    });
                }
            }
            lanes[v].turns = turns;
            changed = true;
        }
        if !changed {
            break;
        }
    }
    // renumber the lanes that stay
    let mut index = vec![usize::MAX; lanes.len()];
    let mut kept = Vec::new();
    for (v, lane) in lanes.into_iter().enumerate() {
        if !stub[v] {
            index[v] = kept.len();
            kept.push(lane);
        }
    }
    for lane in &mut kept {
        lane.turns.retain(|t| index[t.to] != usize::MAX);
        for t in &mut lane.turns {
            t.to = index[t.to];
        }
    }
    DriveGraph { lanes: kept }
}

impl DriveGraph {
    /// The driving lanes of `net` between junctions, and their turns. Parking strips are left
    /// out, and so are Town03's bidirectional centre lanes, which no connection joins.
    /// `rural`: the town's one-lane roads are rural ([`road_class`]).
    pub fn new(net: &RoadNetwork, rural: bool) -> DriveGraph {
        let drives = |k: usize| {
            let l = &net.lanes[k];
            !l.internal && l.kind == LaneKind::Driving
        };
        let mut index = vec![usize::MAX; net.lanes.len()];
        let mut lanes = Vec::new();
        for (k, l) in net.lanes.iter().enumerate() {
            let path = Polyline::new(l.shape.iter().copied());
            if drives(k) && path.points.len() >= 2 {
                index[k] = lanes.len();
                let driving = net.edges[l.edge]
                    .lanes
                    .iter()
                    .filter(|&&m| drives(m))
                    .count();
                lanes.push(DriveLane {
                    lane: k,
                    path,
                    width: l.width,
                    speed: l.speed,
                    class: road_class(driving, rural),
                    turns: Vec::new(),
                });
            }
        }
        for c in &net.connections {
            let (from, to) = (index[c.from], index[c.to]);
            if from == usize::MAX || to == usize::MAX {
                continue;
            }
            let end = *lanes[from].path.points.last().expect("two points at least");
            let start = lanes[to].path.points[0];
            // The internal lanes' points, each lane's first point dropped after the first lane
            // (it repeats the previous lane's end), the ends snapped onto the two lanes' ends:
            // the junction's outline leaves gaps of a few decimetres that would otherwise be
            // short segments pointing anywhere.
            let mut points: Vec<[f32; 2]> = Vec::new();
            for (k, &v) in c.via.iter().enumerate() {
                points.extend(net.lanes[v].shape.iter().skip(usize::from(k > 0)).copied());
            }
            if points.len() >= 2 {
                points[0] = end;
                *points.last_mut().expect("two points") = start;
            } else {
                points = vec![end, start];
            }
            let path = Polyline::new(points);
            let out = lanes[from].path.at(f32::INFINITY).1;
            let into = lanes[to].path.at(0.0).1;
            if wrap(into - out).abs() > U_TURN {
                continue;
            }
            lanes[from].turns.push(Turn {
                to,
                path,
                angle: wrap(into - out),
            });
        }
        contract_stubs(lanes)
    }

    /// Which lanes a vehicle can drive on from for ever, choosing only turns into such lanes:
    /// the lanes left when the dead ends, and the lanes whose every turn leads into one, are
    /// peeled off. (In CARLA's eight towns every lane has a way on, so all are endless; but
    /// each lane of Town04's highway loop is its own cycle, since a lane change is not a
    /// connection.)
    pub fn endless(&self) -> Vec<bool> {
        let n = self.lanes.len();
        let mut reverse = vec![Vec::new(); n];
        let mut ways_on: Vec<usize> = self.lanes.iter().map(|l| l.turns.len()).collect();
        for (v, lane) in self.lanes.iter().enumerate() {
            for t in &lane.turns {
                reverse[t.to].push(v);
            }
        }
        let mut endless = vec![true; n];
        let mut dead: Vec<usize> = (0..n).filter(|&v| ways_on[v] == 0).collect();
        while let Some(v) = dead.pop() {
            if !endless[v] {
                continue;
            }
            endless[v] = false;
            for &u in &reverse[v] {
                ways_on[u] -= 1;
                if ways_on[u] == 0 {
                    dead.push(u);
                }
            }
        }
        endless
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::ALL_TOWNS;

    fn graph(name: &str) -> DriveGraph {
        let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
        DriveGraph::new(
            &RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap(),
            name == "Town07",
        )
    }

    #[test]
    fn dead_ends_and_the_lanes_that_only_lead_there_are_peeled_off() {
        let lane = |turns: &[usize]| DriveLane {
            lane: 0,
            path: Polyline::new([[0.0, 0.0], [1.0, 0.0]]),
            width: 3.0,
            speed: 10.0,
            class: RoadClass::Local,
            turns: turns
                .iter()
                .map(|&to| Turn {
                    to,
                    path: Polyline::new([[1.0, 0.0]]),
                    angle: 0.0,
                })
                .collect(),
        };
        // 0 <-> 1 is a cycle; 2 leads to the cycle or to 3; 3 leads only to the dead end 4
        let g = DriveGraph {
            lanes: vec![lane(&[1]), lane(&[0]), lane(&[0, 3]), lane(&[4]), lane(&[])],
        };
        assert_eq!(g.endless(), vec![true, true, true, false, false]);
    }

    #[test]
    fn lanes_get_their_class_from_their_road() {
        let count = |g: &DriveGraph, c: RoadClass| g.lanes.iter().filter(|l| l.class == c).count();
        let town04 = graph("Town04");
        // the loop: 32 edges of 4 lanes
        assert_eq!(count(&town04, RoadClass::Highway), 128);
        assert!(graph("Town01")
            .lanes
            .iter()
            .all(|l| l.class == RoadClass::Local));
        let town07 = graph("Town07");
        assert!(count(&town07, RoadClass::Rural) > 50 && count(&town07, RoadClass::Local) == 0);
    }

    #[test]
    fn a_polyline_is_walked_by_arc_length() {
        let line = Polyline::new([[0.0, 0.0], [3.0, 0.0], [3.0, 0.0], [3.0, 4.0]]);
        assert_eq!(line.points.len(), 3);
        assert!((line.length() - 7.0).abs() < 1e-6);
        let (p, h) = line.at(5.0);
        assert!((p[0] - 3.0).abs() < 1e-6 && (p[1] - 2.0).abs() < 1e-6);
        assert!((h - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
        assert_eq!(line.at(-1.0).0, [0.0, 0.0]);
        assert_eq!(line.at(99.0).0, [3.0, 4.0]);
        assert_eq!(line.at(3.0).0, [3.0, 0.0]); // a vertex belongs to the segment after it
        assert_eq!(Polyline::new([[1.0, 2.0]]).at(0.5), ([1.0, 2.0], 0.0));
    }

    #[test]
    fn turns_join_lane_ends_and_no_town_has_a_dead_end() {
        for name in ALL_TOWNS {
            let g = graph(name);
            let gap =
                |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            for lane in &g.lanes {
                for t in &lane.turns {
                    let (first, last) = (t.path.points[0], *t.path.points.last().unwrap());
                    assert!(gap(first, *lane.path.points.last().unwrap()) < 1e-3);
                    assert!(gap(last, g.lanes[t.to].path.points[0]) < 1e-3);
                    // the path across a junction is no detour: at most 4x the straight gap + 30 m
                    assert!(t.path.length() < 4.0 * gap(first, last) + 30.0, "{name}");
                }
            }
            let endless = g.endless();
            let total: f32 = g.lanes.iter().map(|l| l.path.length()).sum();
            let lost: f32 = g
                .lanes
                .iter()
                .zip(&endless)
                .filter(|(_, e)| !**e)
                .map(|(l, _)| l.path.length())
                .sum();
            eprintln!(
                "{name}: {} lanes, {lost:.0} of {total:.0} m peeled off",
                g.lanes.len()
            );
            assert!(
                lost < 0.1 * total,
                "{name}: {lost:.0} of {total:.0} m lead to a dead end"
            );
        }
    }
}
