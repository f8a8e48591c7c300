//! The pedestrians' network of a CARLA town: its sidewalks chained point by point, joined
//! around each junction's corners and across its arms by crossings.
//!
//! Around a junction, the sidewalks' ends are taken in order of their angle about its centre.
//! Each neighbouring pair is joined: by a crossing where the straight way between them runs
//! over a lane, by a corner link where it does not.

use super::network::RoadNetwork;
use super::sidewalk::{blocked_by_lane, LaneIndex, Sidewalk};
use super::WalkGraph;

/// Points along a sidewalk are kept at most this far apart (m).
const NODE_SPACING: f32 = 6.0;
/// A sidewalk's end belongs to a junction within this distance of the junction's centre (m).
const JUNCTION_REACH: f32 = 30.0;
/// The longest crossing (m); wider ways across are not walked.
pub const MAX_CROSSING: f32 = 30.0;

fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Whether the straight way from `a` to `b` runs over a lane (sampled every 0.5 m).
fn crosses_a_lane(index: &LaneIndex, a: [f32; 2], b: [f32; 2]) -> bool {
    let n = (dist(a, b) / 0.5).ceil().max(1.0) as usize;
    (1..n).any(|k| {
        let t = k as f32 / n as f32;
        blocked_by_lane(
            index,
            [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
            0.0,
        )
    })
}

/// The walk graph over `walks`, cut down to its largest connected part.
pub fn walk_graph(net: &RoadNetwork, walks: &[Sidewalk]) -> WalkGraph {
    let index = LaneIndex::new(net);
    let mut nodes: Vec<[f32; 2]> = Vec::new();
    let mut links: Vec<(usize, usize, bool)> = Vec::new();
    // each sidewalk end and the sidewalk's direction there
    let mut ends: Vec<usize> = Vec::new();
    let mut tangent: std::collections::HashMap<usize, [f32; 2]> = Default::default();
    for w in walks {
        let n = w.line.len();
        let unit = |a: [f32; 2], b: [f32; 2]| {
            let l = dist(a, b).max(1e-6);
            [(b[0] - a[0]) / l, (b[1] - a[1]) / l]
        };
        let mut last: Option<usize> = None;
        for (k, &p) in w.line.iter().enumerate() {
            let at_end = k == 0 || k + 1 == w.line.len();
            if !at_end && last.is_some_and(|l| dist(nodes[l], p) < NODE_SPACING) {
                continue;
            }
            nodes.push(p);
            if let Some(l) = last {
                links.push((l, nodes.len() - 1, false));
            }
            last = Some(nodes.len() - 1);
            if at_end {
                ends.push(nodes.len() - 1);
                let t = if k == 0 {
                    unit(w.line[0], w.line[1])
                } else {
                    unit(w.line[n - 2], w.line[n - 1])
                };
                tangent.insert(nodes.len() - 1, t);
            }
        }
    }
    for j in &net.junctions {
        let c = j.center;
        let mut near: Vec<(f32, usize)> = ends
            .iter()
            .filter(|&&e| dist(nodes[e], c) < JUNCTION_REACH)
            .map(|&e| ((nodes[e][1] - c[1]).atan2(nodes[e][0] - c[0]), e))
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        if near.len() < 2 {
            continue;
        }
        for k in 0..near.len() {
            let (a, b) = (near[k].1, near[(k + 1) % near.len()].1);
            if near.len() == 2 && k == 1 {
                break; // two ends: one link, not the same one twice
            }
            let (pa, pb) = (nodes[a], nodes[b]);
            let crossing = crosses_a_lane(&index, pa, pb);
            // a crossing joins the two sides of one arm: their sidewalks run side by side
            // and it goes across them, not diagonally through the junction to another arm
            let across = {
                let (ta, tb) = (tangent[&a], tangent[&b]);
                let way = [
                    (pb[0] - pa[0]) / dist(pa, pb).max(1e-6),
                    (pb[1] - pa[1]) / dist(pa, pb).max(1e-6),
                ];
                (ta[0] * tb[0] + ta[1] * tb[1]).abs() > 0.7
                    && (way[0] * ta[0] + way[1] * ta[1]).abs() < 0.6
            };
            if !crossing || (dist(pa, pb) <= MAX_CROSSING && across) {
                links.push((a, b, crossing));
            }
        }
    }
    largest_part(nodes, &links)
}

/// The largest connected part of the graph, renumbered.
fn largest_part(nodes: Vec<[f32; 2]>, links: &[(usize, usize, bool)]) -> WalkGraph {
    let n = nodes.len();
    let mut adjacency: Vec<Vec<(usize, bool)>> = vec![Vec::new(); n];
    for &(a, b, crossing) in links {
        if a != b && !adjacency[a].iter().any(|&(x, _)| x == b) {
            adjacency[a].push((b, crossing));
            adjacency[b].push((a, crossing));
        }
    }
    let mut part = vec![usize::MAX; n];
    let mut sizes = Vec::new();
    for root in 0..n {
        if part[root] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let (mut stack, mut size) = (vec![root], 0usize);
        part[root] = id;
        while let Some(v) = stack.pop() {
            size += 1;
            for &(u, _) in &adjacency[v] {
                if part[u] == usize::MAX {
                    part[u] = id;
                    stack.push(u);
                }
            }
        }
        sizes.push(size);
    }
    let Some(best) = (0..sizes.len()).max_by_key(|&k| sizes[k]) else {
        return WalkGraph::default();
    };
    let mut renumber = vec![usize::MAX; n];
    let mut kept = Vec::new();
    for v in (0..n).filter(|&v| part[v] == best) {
        renumber[v] = kept.len();
        kept.push(nodes[v]);
    }
    let adjacency = (0..n)
        .filter(|&v| part[v] == best)
        .map(|v| {
            adjacency[v]
                .iter()
                .map(|&(u, c)| (renumber[u], c))
                .collect()
        })
        .collect();
    WalkGraph {
        nodes: kept,
        adjacency,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::sidewalk::sidewalks;

    #[test]
    fn the_walk_graph_joins_the_sidewalks_and_crosses_only_where_it_says() {
        for name in ["Town01", "Town02", "Town10HD", "Town05"] {
            let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
            let net = RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
            let walks = sidewalks(&net, 3.0);
            let all: usize = walks.iter().map(|w| w.line.len()).sum();
            let g = walk_graph(&net, &walks);
            let index = LaneIndex::new(&net);
            let mut crossings = 0;
            for (a, links) in g.adjacency.iter().enumerate() {
                for &(b, crossing) in links {
                    let (pa, pb) = (g.nodes[a], g.nodes[b]);
                    assert_eq!(crossing, crosses_a_lane(&index, pa, pb), "{name}");
                    if crossing {
                        assert!(dist(pa, pb) <= MAX_CROSSING);
                        crossings += 1;
                    }
                }
            }
            eprintln!(
                "{name}: {} walk nodes (of {all} sidewalk points), {} crossings",
                g.nodes.len(),
                crossings / 2
            );
            // one network: most of the sidewalks are in it, with crossings at most junctions
            let length: f32 = walks
                .iter()
                .map(|w| crate::town::network::polyline_length(&w.line))
                .sum();
            assert!(g.nodes.len() as f32 > 0.8 * length / NODE_SPACING, "{name}");
            assert!(
                crossings / 2 >= net.junctions.len(),
                "{name}: {} crossings",
                crossings / 2
            );
        }
    }
}
