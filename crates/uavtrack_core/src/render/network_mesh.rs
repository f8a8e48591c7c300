//! The ground of a town built from CARLA's network: lane strips, junction surfaces,
//! sidewalks, lane lines and zebra crossings, as flat triangles.

use super::mesh::{
    Mesh, ASPHALT, DETAIL, GROUND, HIGHWAY, MARKING, NO_CULL, SIDEWALK, YELLOW_LINE,
};
use crate::geometry::Vec3;
use crate::town::carla::NetworkRoads;
use crate::town::drive::Polyline;
use crate::town::surface::{offset_line, triangulate};
use crate::town::{RoadClass, WalkGraph};

/// A flat triangle at `z`, turned to face the sky whatever the order of its corners (a band
/// folds over itself on the inside of a hairpin, a folded junction outline's fan too).
fn up(m: &mut Mesh, a: [f32; 2], b: [f32; 2], c: [f32; 2], z: f32, color: [f32; 3], flags: u8) {
    let p = |q: [f32; 2]| Vec3::new(q[0], q[1], z);
    let ccw = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0.0;
    let (b, c) = if ccw { (b, c) } else { (c, b) };
    m.tri(p(a), p(b), p(c), color, 0, flags);
}

/// A flat band between two polylines of the same length (left and right sides), at `z`.
fn band(m: &mut Mesh, left: &[[f32; 2]], right: &[[f32; 2]], z: f32, color: [f32; 3], flags: u8) {
    for k in 0..left.len().min(right.len()).saturating_sub(1) {
        up(m, right[k], right[k + 1], left[k + 1], z, color, flags);
        up(m, right[k], left[k + 1], left[k], z, color, flags);
    }
}

/// A band of `width` centred on `line`.
fn strip(m: &mut Mesh, line: &[[f32; 2]], width: f32, z: f32, color: [f32; 3], flags: u8) {
    band(
        m,
        &offset_line(line, 0.5 * width),
        &offset_line(line, -0.5 * width),
        z,
        color,
        flags,
    );
}

/// Dashes of 3 m every 9 m along `line`.
fn dashes(m: &mut Mesh, line: &[[f32; 2]], width: f32) {
    let path = Polyline::new(line.iter().copied());
    let mut s = 1.0;
    while s + 3.0 < path.length() {
        let piece: Vec<[f32; 2]> = (0..=3).map(|k| path.at(s + k as f32).0).collect();
        strip(m, &piece, width, 0.03, MARKING, GROUND | NO_CULL | DETAIL);
        s += 9.0;
    }
}

/// The network's ground into `m`, and the zebra crossings of the walk graph's crossings.
pub(super) fn network_ground(roads: &NetworkRoads, walk: &WalkGraph, m: &mut Mesh) {
    let net = &roads.net;
    for j in &net.junctions {
        for t in triangulate(&j.shape) {
            up(
                m,
                j.shape[t[0]],
                j.shape[t[1]],
                j.shape[t[2]],
                0.02,
                ASPHALT,
                GROUND,
            );
        }
    }
    let highway: Vec<bool> = {
        let mut h = vec![false; net.lanes.len()];
        for l in roads
            .drive
            .lanes
            .iter()
            .filter(|l| l.class == RoadClass::Highway)
        {
            h[l.lane] = true;
        }
        h
    };
    for edge in &net.edges {
        let lanes: Vec<_> = edge
            .lanes
            .iter()
            .map(|&l| (&net.lanes[l], highway[l]))
            .collect();
        if lanes.first().is_none_or(|(l, _)| l.internal) {
            continue;
        }
        for (k, (lane, fast)) in lanes.iter().enumerate() {
            let line = Polyline::new(lane.shape.iter().copied()).points;
            let color = if *fast { HIGHWAY } else { ASPHALT };
            strip(m, &line, lane.width, 0.02, color, GROUND);
            let left = offset_line(&line, 0.5 * lane.width);
            if k + 1 < lanes.len() {
                dashes(m, &left, 0.12);
            } else if edge.id.starts_with('-') {
                // the centre line, drawn once for the two directions of a road
                strip(m, &left, 0.16, 0.03, YELLOW_LINE, GROUND | NO_CULL | DETAIL);
            }
        }
    }
    for w in &roads.sidewalks {
        strip(m, &w.line, w.width, 0.12, SIDEWALK, 0);
    }
    for (a, links) in walk.adjacency.iter().enumerate() {
        for &(b, _) in links.iter().filter(|(b, crossing)| *crossing && *b > a) {
            zebra(m, walk.nodes[a], walk.nodes[b]);
        }
    }
}

/// Stripes 0.5 m wide every 1 m across the way from `a` to `b`, 3 m long.
fn zebra(m: &mut Mesh, a: [f32; 2], b: [f32; 2]) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    if len < 1.0 {
        return;
    }
    let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
    let mut s = 0.75;
    while s + 0.5 < len - 0.75 {
        let piece = [
            [a[0] + u[0] * s, a[1] + u[1] * s],
            [a[0] + u[0] * (s + 0.5), a[1] + u[1] * (s + 0.5)],
        ];
        strip(m, &piece, 3.0, 0.04, MARKING, 0);
        s += 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::ALL_TOWNS;

    #[test]
    fn every_network_town_gets_a_ground_facing_up() {
        for name in ALL_TOWNS {
            let town = crate::town::carla::build(name).unwrap();
            let roads = town.network.as_ref().unwrap();
            let mut m = Mesh::default();
            network_ground(roads, &town.walk, &mut m);
            assert!(m.tris.len() > 1000, "{name}: {} triangles", m.tris.len());
            // flat decals all face the sky (the renderer culls back faces of the ground)
            let down = m.tris.iter().filter(|t| t.normal.z < 0.99).count();
            assert!(down == 0, "{name}: {down} ground triangles not facing up");
        }
    }
}
