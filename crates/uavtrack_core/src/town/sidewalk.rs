//! Sidewalks of a CARLA town, derived from its road network (the files have none): a strip
//! along each carriageway's outer edge, wherever no lane or junction lies under it.
//!
//! Both sides of every edge are tried. The side that faces the opposite direction's lanes,
//! or a junction, is dropped sample by sample, so a two-way road keeps its two outer sides
//! and a one-way street keeps both of its own.

use super::drive::Polyline;
use super::network::RoadNetwork;
use super::surface::offset_line;
use std::collections::HashMap;

/// Edges with this many lanes or more are highways: no sidewalk (Town04's loop, Town06).
pub const HIGHWAY_LANES: usize = 4;
/// Free space kept between a sidewalk's edge and any lane's edge (m).
const CLEARANCE: f32 = 0.3;
/// Samples along a sidewalk (m); a run shorter than `MIN_RUN` is dropped.
const STEP: f32 = 2.0;
const MIN_RUN: f32 = 6.0;

/// One run of sidewalk beside one edge.
#[derive(Clone, Debug)]
pub struct Sidewalk {
    /// Index into [`RoadNetwork::edges`].
    pub edge: usize,
    /// Whether it runs along the edge's right (lane 0) side.
    pub right: bool,
    /// The centre line, in the edge's direction, sampled every 2 m or less.
    pub line: Vec<[f32; 2]>,
    pub width: f32,
}

/// Lane segments in a uniform grid, for "is this point on a lane?".
pub(crate) struct LaneIndex<'a> {
    cell: f32,
    cells: HashMap<(i32, i32), Vec<usize>>,
    /// (a, b, half width) per segment
    segments: Vec<([f32; 2], [f32; 2], f32)>,
    junctions: Vec<&'a [[f32; 2]]>,
}

fn cell_of(p: [f32; 2], cell: f32) -> (i32, i32) {
    ((p[0] / cell).floor() as i32, (p[1] / cell).floor() as i32)
}

fn distance_to_segment(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
}

/// Even-odd rule.
pub fn point_in_polygon(p: [f32; 2], poly: &[[f32; 2]]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

impl<'a> LaneIndex<'a> {
    pub(crate) fn new(net: &'a RoadNetwork) -> LaneIndex<'a> {
        let cell = 16.0;
        let mut index = LaneIndex {
            cell,
            cells: HashMap::new(),
            segments: Vec::new(),
            junctions: net.junctions.iter().map(|j| j.shape.as_slice()).collect(),
        };
        for lane in &net.lanes {
            index.add_line(&lane.shape, 0.5 * lane.width);
        }
        index
    }

    /// Adds a strip of `half` width each side of `line` (widths up to 10 m).
    pub(crate) fn add_line(&mut self, line: &[[f32; 2]], half: f32) {
        for w in line.windows(2) {
            let k = self.segments.len();
            self.segments.push((w[0], w[1], half));
            // every cell the segment's box touches, grown by one cell for the widths
            let (c0, c1) = (cell_of(w[0], self.cell), cell_of(w[1], self.cell));
            for x in c0.0.min(c1.0) - 1..=c0.0.max(c1.0) + 1 {
                for y in c0.1.min(c1.1) - 1..=c0.1.max(c1.1) + 1 {
                    self.cells.entry((x, y)).or_default().push(k);
                }
            }
        }
    }

    /// Whether a disc of `radius` at `p` touches a lane or lies in a junction.
    pub(crate) fn blocked(&self, p: [f32; 2], radius: f32) -> bool {
        blocked_by_lane(self, p, radius)
            || self
                .junctions
                .iter()
                .any(|j| j.len() >= 3 && point_in_polygon(p, j))
    }
}

/// Whether a disc of `radius` at `p` touches a lane (junctions' internal lanes included).
pub(crate) fn blocked_by_lane(index: &LaneIndex, p: [f32; 2], radius: f32) -> bool {
    index.cells.get(&cell_of(p, index.cell)).is_some_and(|ks| {
        ks.iter().any(|&k| {
            let (a, b, half) = index.segments[k];
            distance_to_segment(p, a, b) < half + radius
        })
    })
}

/// The sidewalks of `net`, each `width` wide.
pub fn sidewalks(net: &RoadNetwork, width: f32) -> Vec<Sidewalk> {
    let index = LaneIndex::new(net);
    let mut out = Vec::new();
    for (e, edge) in net.edges.iter().enumerate() {
        let lanes: Vec<_> = edge.lanes.iter().map(|&l| &net.lanes[l]).collect();
        if lanes.is_empty() || lanes[0].internal || lanes.len() >= HIGHWAY_LANES {
            continue;
        }
        for right in [true, false] {
            let outer = if right {
                lanes[0]
            } else {
                lanes[lanes.len() - 1]
            };
            let side = if right { -1.0 } else { 1.0 };
            let centre = Polyline::new(outer.shape.iter().copied());
            let line = Polyline::new(offset_line(
                &centre.points,
                side * (0.5 * (outer.width + width) + CLEARANCE + 0.05),
            ));
            let samples = (line.length() / STEP).ceil().max(1.0) as usize;
            let mut run: Vec<[f32; 2]> = Vec::new();
            let mut flush = |run: &mut Vec<[f32; 2]>| {
                if Polyline::new(run.iter().copied()).length() >= MIN_RUN {
                    out.push(Sidewalk {
                        edge: e,
                        right,
                        line: run.clone(),
                        width,
                    });
                }
                run.clear();
            };
            for k in 0..=samples {
                let p = line.at(line.length() * k as f32 / samples as f32).0;
                if index.blocked(p, 0.5 * width + CLEARANCE) {
                    flush(&mut run);
                } else {
                    run.push(p);
                }
            }
            flush(&mut run);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::network::polyline_length;

    fn net(name: &str) -> RoadNetwork {
        let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
        RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    #[test]
    fn sidewalks_clear_every_lane_and_line_most_urban_roads() {
        for name in ["Town01", "Town02", "Town10HD"] {
            let net = net(name);
            let walks = sidewalks(&net, 3.0);
            for w in &walks {
                for &p in &w.line {
                    for lane in &net.lanes {
                        for s in lane.shape.windows(2) {
                            let d = distance_to_segment(p, s[0], s[1]);
                            assert!(d >= 0.5 * lane.width + 1.5 + CLEARANCE - 1e-3, "{name}");
                        }
                    }
                }
            }
            // each direction's edge has its own outer (right) side: the sidewalks line most
            let walked: f32 = walks.iter().map(|w| polyline_length(&w.line)).sum();
            let sides: f32 = net
                .edges
                .iter()
                .filter_map(|e| e.lanes.first().map(|&l| &net.lanes[l]))
                .filter(|l| !l.internal)
                .map(|l| l.length)
                .sum();
            eprintln!("{name}: {walked:.0} m of sidewalk beside {sides:.0} m of outer sides");
            assert!(walked > 0.8 * sides, "{name}: {walked:.0} m of sidewalk");
        }
    }

    #[test]
    fn highways_have_no_sidewalk() {
        let net = net("Town04");
        for w in sidewalks(&net, 3.0) {
            assert!(net.edges[w.edge].lanes.len() < HIGHWAY_LANES);
        }
    }

    #[test]
    fn a_point_is_in_a_polygon_by_the_even_odd_rule() {
        let ell = [
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        assert!(point_in_polygon([0.5, 2.5], &ell));
        assert!(!point_in_polygon([2.0, 2.0], &ell));
    }
}
