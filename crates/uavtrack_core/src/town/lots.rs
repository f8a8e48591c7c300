//! Buildings and street furniture of a CARLA town, placed along its sidewalks in the town's
//! character (its [`TownStyle`]): lots of the style's frontage along each sidewalk, set back
//! by the style's setback, each built on with the style's density and heights; poles and
//! street trees at the curb, field trees in the open. Deterministic per town.
//!
//! Buildings stay axis-aligned boxes, as the scene and the renderer take them: along a road
//! that runs diagonally a lot gets a smaller square footprint. A lot is left empty where its
//! box would touch a lane, a junction, a sidewalk, a walk link or another building.

use super::build::{tree, FACADES};
use super::network::RoadNetwork;
use super::sidewalk::{LaneIndex, Sidewalk};
use super::{Building, Obstacle, ObstacleKind, TownStyle, WalkGraph};
use crate::rng::Rng;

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
                color: *rng.pick(&FACADES),
            };
            if !footprint_blocked(&index, &b) && !out.iter().any(|o| overlaps(o, &b)) {
                out.push(b);
            }
        }
    }
    out
}

/// Poles and street trees at the curb side of each sidewalk (poles every `pole_spacing`,
/// trees every `tree_spacing` where the style has them), and the style's field trees in the
/// open, off roads, sidewalks, walk links and buildings.
pub fn place_furniture(
    rng: &mut Rng,
    net: &RoadNetwork,
    walks: &[Sidewalk],
    graph: &WalkGraph,
    buildings: &[Building],
    style: &TownStyle,
) -> Vec<Obstacle> {
    let mut out = Vec::new();
    for w in walks {
        let line = super::drive::Polyline::new(w.line.iter().copied());
        // towards the road: the right sidewalk's road is on its left
        let toward = if w.right { 1.0 } else { -1.0 };
        let curb = |s: f32, inset: f32| {
            let (p, h) = line.at(s);
            let k = toward * (0.5 * w.width - inset);
            [p[0] - h.sin() * k, p[1] + h.cos() * k]
        };
        let mut s = rng.range(0.0, style.pole_spacing);
        while s < line.length() {
            let position = curb(s, 0.3);
            out.push(Obstacle {
                kind: ObstacleKind::Pole,
                position,
                height: rng.range(6.0, 8.0),
                radius: 0.12,
                canopy: 0.0,
            });
            s += style.pole_spacing;
        }
        if let Some(spacing) = style.tree_spacing {
            let mut s = rng.range(2.0, spacing);
            while s < line.length() {
                out.push(tree(rng, curb(s, 0.45), (1.3, 2.2), 0.18));
                s += spacing * rng.range(0.8, 1.3);
            }
        }
    }
    let index = occupied(net, walks, graph);
    let [x0, y0, x1, y1] = net.bounds;
    let (mut placed, mut tries) = (0, 0);
    while placed < style.field_trees && tries < style.field_trees * 30 {
        tries += 1;
        let p = [rng.range(x0, x1), rng.range(y0, y1)];
        let clear = buildings.iter().all(|b| {
            (p[0] - b.center[0]).abs() > b.half[0] + 4.0
                || (p[1] - b.center[1]).abs() > b.half[1] + 4.0
        });
        if clear && !index.blocked(p, 4.0) {
            out.push(tree(rng, p, (1.8, 3.2), 0.25));
            placed += 1;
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
    fn street_furniture_stands_on_the_sidewalks_and_field_trees_in_the_open() {
        for name in ["Town07", "Town10HD"] {
            let (net, walks, graph, buildings) = build(name);
            let style = town_style(name).unwrap();
            let mut rng = Rng::stream(0x0b57_u64, name);
            let things = place_furniture(&mut rng, &net, &walks, &graph, &buildings, &style);
            let lanes = LaneIndex::new(&net);
            let mut on_walks = LaneIndex::new(&net);
            for w in &walks {
                on_walks.add_line(&w.line, 0.5 * w.width);
            }
            let trees = things
                .iter()
                .filter(|o| o.kind == ObstacleKind::Tree)
                .count();
            for o in &things {
                // nothing on a lane; poles and street trees on a sidewalk
                assert!(
                    !super::super::sidewalk::blocked_by_lane(&lanes, o.position, 0.1),
                    "{name}"
                );
                let street = o.kind == ObstacleKind::Pole || o.radius < 0.2;
                assert!(!street || on_walks.blocked(o.position, 0.0), "{name}");
            }
            assert!(
                things.len() > 20 && trees > 0,
                "{name}: {} things, {trees} trees",
                things.len()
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
