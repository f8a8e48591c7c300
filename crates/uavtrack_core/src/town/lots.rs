//! Buildings of a CARLA town, placed behind its sidewalks in the town's character (its
//! [`TownStyle`]): lots of the style's frontage along each sidewalk, set back by the style's
//! setback, each built on with the style's density and heights. Deterministic per town.
//!
//! Buildings stay axis-aligned boxes, as the scene and the renderer take them: along a road
//! that runs diagonally a lot gets a smaller square footprint. A lot is left empty where its
//! box would touch a lane, a junction, a sidewalk, a walk link or another building.

use super::network::RoadNetwork;
use super::sidewalk::{LaneIndex, Sidewalk};
use super::{Building, TownStyle, WalkGraph};
use crate::rng::Rng;

/// The palette of facades (as the procedural towns').
const PALETTE: [[u8; 3]; 8] = [
    [196, 180, 150],
    [170, 120, 95],
    [150, 150, 155],
    [210, 205, 190],
    [120, 110, 100],
    [185, 160, 130],
    [95, 105, 120],
    [200, 190, 170],
];
/// Lot depth behind the setback (m).
const DEPTH: (f32, f32) = (10.0, 22.0);
/// Free space kept around a building (m).
const MARGIN: f32 = 0.5;

fn overlaps(a: &Building, b: &Building) -> bool {
    (0..2).all(|k| (a.center[k] - b.center[k]).abs() < a.half[k] + b.half[k] + MARGIN)
}

/// Whether the footprint touches anything in `index` (sampled every 1.5 m, edges included).
fn footprint_blocked(index: &LaneIndex, b: &Building) -> bool {
    let steps = |half: f32| (2.0 * half / 1.5).ceil().max(1.0) as usize;
    let (nx, ny) = (steps(b.half[0]), steps(b.half[1]));
    (0..=nx).any(|i| {
        (0..=ny).any(|j| {
            let x = b.center[0] - b.half[0] + 2.0 * b.half[0] * i as f32 / nx as f32;
            let y = b.center[1] - b.half[1] + 2.0 * b.half[1] * j as f32 / ny as f32;
            index.blocked([x, y], MARGIN)
        })
    })
}

/// The lanes, junctions, sidewalks and walk links of a town, where no building may stand.
fn occupied<'a>(net: &'a RoadNetwork, walks: &[Sidewalk], graph: &WalkGraph) -> LaneIndex<'a> {
    let mut index = LaneIndex::new(net);
    for w in walks {
        index.add_line(&w.line, 0.5 * w.width);
    }
    for (a, links) in graph.adjacency.iter().enumerate() {
        for &(b, _) in links.iter().filter(|(b, _)| *b > a) {
            index.add_line(&[graph.nodes[a], graph.nodes[b]], 1.0);
        }
    }
    index
}

/// The buildings along `walks`, off `net`'s lanes and junctions, the sidewalks and the walk
/// graph's links.
pub fn place_buildings(
    rng: &mut Rng,
    net: &RoadNetwork,
    walks: &[Sidewalk],
    graph: &WalkGraph,
    style: &TownStyle,
) -> Vec<Building> {
    let index = occupied(net, walks, graph);
    let mut out: Vec<Building> = Vec::new();
    for w in walks {
        let line = super::drive::Polyline::new(w.line.iter().copied());
        // the side away from the road: the sidewalk runs in its edge's direction
        let away = if w.right { -1.0 } else { 1.0 };
        let mut s = rng.range(0.0, style.lot_frontage.0);
        while s < line.length() {
            let frontage = rng.range(style.lot_frontage.0, style.lot_frontage.1);
            let (p, heading) = line.at(s + 0.5 * frontage);
            s += frontage;
            if !rng.chance(style.building_density) {
                continue;
            }
            let (along, normal) = (
                [heading.cos(), heading.sin()],
                [-heading.sin(), heading.cos()],
            );
            let depth = rng.range(DEPTH.0, DEPTH.1);
            let setback = rng.range(style.setback.0, style.setback.1);
            let reach = 0.5 * w.width + setback + 0.5 * depth;
            let centre = [
                p[0] + away * normal[0] * reach,
                p[1] + away * normal[1] * reach,
            ];
            let gap = rng.range(0.6, 2.0);
            // the footprint's half sides along x and y: the road's direction picks which side
            // is the frontage; a diagonal road gets the smaller square
            let (front, deep) = ((0.5 * frontage - gap).max(2.0), 0.5 * depth);
            let half_xy = if along[0].abs() > 0.85 {
                [front, deep]
            } else if along[1].abs() > 0.85 {
                [deep, front]
            } else {
                [front.min(deep) * 0.7; 2]
            };
            let t = rng.f32().powf(style.height_skew);
            let height =
                style.building_height.0 + t * (style.building_height.1 - style.building_height.0);
            let b = Building {
                center: [centre[0], centre[1], 0.5 * height],
                half: [half_xy[0], half_xy[1], 0.5 * height],
                color: *rng.pick(&PALETTE),
            };
            if !footprint_blocked(&index, &b) && !out.iter().any(|o| overlaps(o, &b)) {
                out.push(b);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::sidewalk::sidewalks;
    use crate::town::town_style;
    use crate::town::walk::walk_graph;

    fn build(name: &str) -> (RoadNetwork, Vec<Sidewalk>, WalkGraph, Vec<Building>) {
        let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
        let net = RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let style = town_style(name).unwrap();
        let walks = sidewalks(&net, style.sidewalk);
        let graph = walk_graph(&net, &walks);
        let mut rng = Rng::stream(0x7077_u64, name);
        let b = place_buildings(&mut rng, &net, &walks, &graph, &style);
        (net, walks, graph, b)
    }

    #[test]
    fn buildings_line_the_streets_and_stay_off_roads_sidewalks_and_paths() {
        for name in ["Town01", "Town10HD", "Town05"] {
            let (net, walks, graph, buildings) = build(name);
            // brute force over the same things, every link both ways
            let index = occupied(&net, &walks, &graph);
            for (k, b) in buildings.iter().enumerate() {
                assert!(!footprint_blocked(&index, b), "{name}: building {k}");
                assert!(
                    buildings[..k].iter().all(|o| !overlaps(o, b)),
                    "{name}: building {k}"
                );
            }
            let length: f32 = walks
                .iter()
                .map(|w| crate::town::network::polyline_length(&w.line))
                .sum();
            eprintln!(
                "{name}: {} buildings along {length:.0} m of sidewalk",
                buildings.len()
            );
            assert!(
                buildings.len() as f32 > length / 100.0,
                "{name}: {} buildings",
                buildings.len()
            );
        }
    }

    #[test]
    fn the_same_town_gets_the_same_buildings() {
        let (a, b) = (build("Town02").3, build("Town02").3);
        assert_eq!(a.len(), b.len());
        assert!(a
            .iter()
            .zip(&b)
            .all(|(x, y)| x.center == y.center && x.half == y.half));
    }
}
