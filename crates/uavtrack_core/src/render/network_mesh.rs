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

/// Dashes of 3 m every 9 m along `line`, each one straight quad (two triangles, where a bent
/// dash took six): on a bend of 8 m radius a 3 m chord strays 14 cm from the arc.
fn dashes(m: &mut Mesh, line: &[[f32; 2]], width: f32) {
    let path = Polyline::new(line.iter().copied());
    let mut s = 1.0;
    while s + 3.0 < path.length() {
        let piece = [path.at(s).0, path.at(s + 3.0).0];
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
        let lines: Vec<_> = lanes
            .iter()
            .map(|(l, _)| Polyline::new(l.shape.iter().copied()).points)
            .collect();
        let color = |fast: bool| if fast { HIGHWAY } else { ASPHALT };
        // One band from the right edge of lane 0 to the left edge of the last lane, where the
        // lanes run side by side point for point (they do in CARLA's networks): a third of
        // the triangles of a 3-lane road, and no seams between its lanes.
        let (first, last) = (lanes[0], lanes[lanes.len() - 1]);
        if lines.iter().all(|l| l.len() == lines[0].len()) && lanes.iter().all(|l| l.1 == first.1) {
            let right = offset_line(&lines[0], -0.5 * first.0.width);
            let left = offset_line(&lines[lines.len() - 1], 0.5 * last.0.width);
            band(m, &left, &right, 0.02, color(first.1), GROUND);
        } else {
            for (line, (lane, fast)) in lines.iter().zip(&lanes) {
                strip(m, line, lane.width, 0.02, color(*fast), GROUND);
            }
        }
        for (k, (line, (lane, _))) in lines.iter().zip(&lanes).enumerate() {
            let left = offset_line(line, 0.5 * lane.width);
            if k + 1 < lanes.len() {
                dashes(m, &left, 0.12);
            } else if edge.id.starts_with('-') {
                // the centre line, drawn once for the two directions of a road
                strip(m, &left, 0.16, 0.03, YELLOW_LINE, GROUND | NO_CULL | DETAIL);
            }
        }
    }
    for w in &roads.sidewalks {
        // sampled every 2 m for the walk graph; straight stretches need only their ends
        strip(m, &simplify(&w.line, 0.02), w.width, 0.12, SIDEWALK, 0);
    }
    for (a, links) in walk.adjacency.iter().enumerate() {
        for &(b, _) in links.iter().filter(|(b, crossing)| *crossing && *b > a) {
            zebra(m, walk.nodes[a], walk.nodes[b]);
        }
    }
}

/// `line` with the points dropped that lie within `tolerance` of the segment between the
/// points kept around them (Douglas-Peucker); the ends always stay.
fn simplify(line: &[[f32; 2]], tolerance: f32) -> Vec<[f32; 2]> {
    if line.len() < 3 {
        return line.to_vec();
    }
    let mut keep = vec![false; line.len()];
    let mut spans = vec![(0, line.len() - 1)];
    while let Some((a, b)) = spans.pop() {
        keep[a] = true;
        keep[b] = true;
        let (p, q) = (line[a], line[b]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len2 = (dx * dx + dy * dy).max(1e-12);
        let off = |r: [f32; 2]| {
            let t = (((r[0] - p[0]) * dx + (r[1] - p[1]) * dy) / len2).clamp(0.0, 1.0);
            ((r[0] - p[0] - t * dx).powi(2) + (r[1] - p[1] - t * dy).powi(2)).sqrt()
        };
        let far = (a + 1..b)
            .map(|k| (k, off(line[k])))
            .max_by(|x, y| x.1.total_cmp(&y.1));
        if let Some((k, _)) = far.filter(|&(_, d)| d > tolerance) {
            spans.push((a, k));
            spans.push((k, b));
        }
    }
    line.iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|(p, _)| *p)
        .collect()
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
    fn simplify_keeps_the_corners_and_drops_the_straight_run() {
        // a straight 10 m sampled every metre, then a right angle and 4 m more
        let mut line: Vec<[f32; 2]> = (0..=10).map(|k| [k as f32, 0.0]).collect();
        line.extend((1..=4).map(|k| [10.0, k as f32]));
        assert_eq!(
            simplify(&line, 0.02),
            vec![[0.0, 0.0], [10.0, 0.0], [10.0, 4.0]]
        );
        // a bend within the tolerance goes, one beyond it stays
        let bent = [[0.0, 0.0], [5.0, 0.01], [10.0, 0.0]];
        assert_eq!(simplify(&bent, 0.02).len(), 2);
        assert_eq!(simplify(&bent, 0.005).len(), 3);
        assert_eq!(simplify(&[[1.0, 2.0]], 0.02), vec![[1.0, 2.0]]);
        assert!(simplify(&[], 0.02).is_empty());
    }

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
