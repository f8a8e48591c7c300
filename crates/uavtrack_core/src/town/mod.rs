//! The eight towns, from either of two road sources ([`RoadSource`]): CARLA's own road
//! networks (`carla`, the paper's towns) or a procedural road grid in the style of CARLA's
//! namesake (`procedural`, the benchmark's towns before CARLA's). Either way a town has lanes,
//! junctions, sidewalks and crossings, buildings and street furniture, built deterministically
//! from the town's name.

use crate::error::Result;
use crate::geometry::Vec3;
use crate::rng::Rng;
use crate::scene::StaticScene;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

mod build;
pub mod carla;
pub mod drive;
pub mod lots;
pub mod network;
pub mod sidewalk;
mod style;
pub mod surface;
pub mod walk;
use build::{build_buildings, build_crossings, build_obstacles, build_walk_graph};
pub use style::{town_style, RoadClass, TownStyle};

pub const SEEN_TOWNS: [&str; 5] = ["Town02", "Town05", "Town06", "Town07", "Town10HD"];
pub const UNSEEN_TOWNS: [&str; 3] = ["Town01", "Town03", "Town04"];
pub const ALL_TOWNS: [&str; 8] = [
    "Town01", "Town02", "Town03", "Town04", "Town05", "Town06", "Town07", "Town10HD",
];

/// Where a town's roads come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RoadSource {
    /// CARLA's road network of the town (`maps/TownXX.net.xml`): the paper's towns.
    Carla,
    /// A road grid generated in the style of CARLA's namesake: the towns of every episode
    /// spec written before the CARLA networks (a spec without the field reads as this).
    Procedural,
}

impl RoadSource {
    pub const NAMES: [&'static str; 2] = ["carla", "procedural"];

    pub fn as_str(self) -> &'static str {
        match self {
            RoadSource::Carla => "carla",
            RoadSource::Procedural => "procedural",
        }
    }

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "carla" => Ok(RoadSource::Carla),
            "procedural" => Ok(RoadSource::Procedural),
            _ => Err(crate::error::invalid(
                "roads",
                format!("{name:?}"),
                &format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }

    /// What a spec that predates the field was drawn on.
    pub fn before_carla() -> Self {
        RoadSource::Procedural
    }
}

/// The presets' source: CARLA's road networks, on which the bundled model is trained. The
/// procedural grid stays a named option (`--roads procedural`), and the source of every spec
/// recorded before the field existed ([`RoadSource::before_carla`]).
impl Default for RoadSource {
    fn default() -> Self {
        RoadSource::Carla
    }
}

/// A straight road between two adjacent intersections.
#[derive(Clone, Debug, Serialize)]
pub struct Road {
    pub a: usize,
    pub b: usize,
    pub class: RoadClass,
    pub lanes_per_dir: u8,
    pub lane_width: f32,
    pub sidewalk: f32,
    /// Half the carriageway width.
    pub half_width: f32,
}

/// A directed driving corridor along one road (all lanes of one direction).
#[derive(Clone, Debug, Serialize)]
pub struct LaneEdge {
    pub road: usize,
    pub from: usize,
    pub to: usize,
    /// Unit direction of travel.
    pub dir: [f32; 2],
    pub lanes: u8,
}

#[derive(Clone, Copy, Debug, Serialize)]
pub struct Building {
    pub center: [f32; 3],
    pub half: [f32; 3],
    pub color: [u8; 3],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleKind {
    Pole,
    Tree,
}

/// Street furniture: poles and trees.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Obstacle {
    pub kind: ObstacleKind,
    pub position: [f32; 2],
    pub height: f32,
    /// Trunk / pole half width.
    pub radius: f32,
    /// Tree canopy radius (0 for poles).
    pub canopy: f32,
}

impl Obstacle {
    /// Height of the trunk (the pole itself for poles); a canopy ball sits on top of it.
    pub fn trunk_height(&self) -> f32 {
        match self.kind {
            ObstacleKind::Pole => self.height,
            ObstacleKind::Tree => self.height - 1.8 * self.canopy,
        }
    }

    /// Centre height of the canopy ball.
    pub fn canopy_center(&self) -> f32 {
        self.trunk_height() + 0.8 * self.canopy
    }
}

/// A zebra crossing: a rectangle across a road arm next to an intersection.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Crossing {
    pub center: [f32; 2],
    pub half: [f32; 2],
}

/// The pedestrian network: sidewalk corners joined by sidewalks and crossings.
#[derive(Clone, Debug, Default, Serialize)]
pub struct WalkGraph {
    pub nodes: Vec<[f32; 2]>,
    /// (neighbour, is_crossing)
    pub adjacency: Vec<Vec<(usize, bool)>>,
}

/// A whole town: static geometry, road and walk graphs, and the rapier scene for queries.
pub struct Town {
    pub name: String,
    pub style: TownStyle,
    pub nodes: Vec<[f32; 2]>,
    pub node_grid: (usize, usize),
    pub roads: Vec<Road>,
    pub lane_edges: Vec<LaneEdge>,
    /// Outgoing lane edges per node.
    pub out_edges: Vec<Vec<usize>>,
    /// Half-size of each intersection box (x, y).
    pub junction_half: Vec<[f32; 2]>,
    pub buildings: Vec<Building>,
    pub obstacles: Vec<Obstacle>,
    pub crossings: Vec<Crossing>,
    pub walk: WalkGraph,
    /// (min_x, min_y, max_x, max_y)
    pub bounds: [f32; 4],
    pub scene: StaticScene,
    /// CARLA's roads, for a town built from its network (the grid's fields are then empty).
    pub network: Option<carla::NetworkRoads>,
}

fn cumulative(rng: &mut Rng, n: usize, block: (f32, f32)) -> Vec<f32> {
    let mut v = vec![0.0];
    for _ in 1..n {
        let last = *v.last().unwrap();
        v.push(last + rng.range(block.0, block.1).round());
    }
    let mid = v.last().unwrap() * 0.5;
    v.iter().map(|x| x - mid).collect()
}

impl Town {
    /// Generates a town from its name (deterministic).
    pub fn generate(name: &str) -> Result<Town> {
        let style = town_style(name)?;
        let mut rng = Rng::stream(0x7077_u64, name);
        let xs = cumulative(&mut rng, style.nodes_x, style.block_x);
        let ys = cumulative(&mut rng, style.nodes_y, style.block_y);
        let (nx, ny) = (xs.len(), ys.len());
        let node = |i: usize, j: usize| j * nx + i;
        let mut nodes = Vec::with_capacity(nx * ny);
        for y in &ys {
            for x in &xs {
                nodes.push([*x, *y]);
            }
        }
        // Road class per grid line: ring roads on the border, main roads in the middle.
        let line_class = |k: usize, n: usize| {
            if k == 0 || k + 1 == n {
                style.ring
            } else if k == n / 2 {
                style.main
            } else {
                style.inner
            }
        };
        let col_class: Vec<RoadClass> = (0..nx).map(|i| line_class(i, nx)).collect();
        let row_class: Vec<RoadClass> = (0..ny).map(|j| line_class(j, ny)).collect();
        let half_of = |c: RoadClass| c.lanes_per_dir() as f32 * c.lane_width();
        let sidewalk_of = |c: RoadClass| if c.walkable() { style.sidewalk } else { 2.0 };

        let mut roads = Vec::new();
        let mut make_road = |a: usize, b: usize, class: RoadClass| {
            roads.push(Road {
                a,
                b,
                class,
                lanes_per_dir: class.lanes_per_dir(),
                lane_width: class.lane_width(),
                sidewalk: sidewalk_of(class),
                half_width: half_of(class),
            });
        };
        for (j, rc) in row_class.iter().enumerate() {
            for i in 0..nx - 1 {
                make_road(node(i, j), node(i + 1, j), *rc);
            }
        }
        for (i, cc) in col_class.iter().enumerate() {
            for j in 0..ny - 1 {
                make_road(node(i, j), node(i, j + 1), *cc);
            }
        }
        let junction_half: Vec<[f32; 2]> = (0..nx * ny)
            .map(|k| {
                let (i, j) = (k % nx, k / nx);
                [half_of(col_class[i]), half_of(row_class[j])]
            })
            .collect();

        let mut lane_edges = Vec::new();
        let mut out_edges = vec![Vec::new(); nodes.len()];
        for (r, road) in roads.iter().enumerate() {
            for (from, to) in [(road.a, road.b), (road.b, road.a)] {
                let d = [nodes[to][0] - nodes[from][0], nodes[to][1] - nodes[from][1]];
                let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
                out_edges[from].push(lane_edges.len());
                lane_edges.push(LaneEdge {
                    road: r,
                    from,
                    to,
                    dir: [d[0] / len, d[1] / len],
                    lanes: road.lanes_per_dir,
                });
            }
        }

        let crossings = build_crossings(&nodes, &roads, &junction_half);
        let walk = build_walk_graph(
            &nodes,
            nx,
            ny,
            &roads,
            &junction_half,
            &col_class,
            &row_class,
            &style,
        );
        let buildings = build_buildings(&mut rng, &xs, &ys, &col_class, &row_class, &style);
        let obstacles = build_obstacles(
            &mut rng,
            &nodes,
            &roads,
            &junction_half,
            &buildings,
            &xs,
            &ys,
            &style,
        );

        let margin = 40.0;
        let bounds = [
            xs[0] - margin,
            ys[0] - margin,
            xs[nx - 1] + margin,
            ys[ny - 1] + margin,
        ];
        let scene = StaticScene::build(&buildings, &obstacles, bounds);
        Ok(Town {
            name: name.to_string(),
            style,
            nodes,
            node_grid: (nx, ny),
            roads,
            lane_edges,
            out_edges,
            junction_half,
            buildings,
            obstacles,
            crossings,
            walk,
            bounds,
            scene,
            network: None,
        })
    }

    /// The town from a process-wide cache: each town is built once per road source and shared
    /// by all worlds.
    pub fn get(name: &str, source: RoadSource) -> Result<Arc<Town>> {
        type Cache = Mutex<HashMap<(String, RoadSource), Arc<Town>>>;
        static CACHE: OnceLock<Cache> = OnceLock::new();
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        let key = (name.to_string(), source);
        if let Some(t) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
            return Ok(t.clone());
        }
        let town = Arc::new(match source {
            RoadSource::Carla => carla::build(name)?,
            RoadSource::Procedural => Town::generate(name)?,
        });
        let mut guard = cache.lock().unwrap_or_else(|e| e.into_inner());
        Ok(guard.entry(key).or_insert(town).clone())
    }

    /// Where this town's roads come from.
    pub fn source(&self) -> RoadSource {
        if self.network.is_some() {
            RoadSource::Carla
        } else {
            RoadSource::Procedural
        }
    }

    /// A town of only `buildings` on flat ground within `bounds` (no roads, sidewalks or street
    /// furniture), for hand-made scenes such as [`crate::world::World::from_scene`].
    ///
    /// Each one gets a fresh name, `hand-made-N`: the renderer caches a town's static mesh by
    /// name, so two hand-made towns must never share one.
    pub fn hand_made(buildings: Vec<Building>, bounds: [f32; 4]) -> Town {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let name = format!("hand-made-{}", NEXT.fetch_add(1, Ordering::Relaxed));
        // The style only steers generation and actor spawning, which a town without roads or
        // sidewalks has no use for.
        let style = town_style("Town02").expect("Town02 is a built-in town");
        Town::without_grid(name, style, buildings, Vec::new(), bounds)
    }

    /// A town of `buildings` and `obstacles` within `bounds` with its static scene, and no
    /// procedural grid, walk graph or CARLA roads (which the caller may add).
    fn without_grid(
        name: String,
        style: TownStyle,
        buildings: Vec<Building>,
        obstacles: Vec<Obstacle>,
        bounds: [f32; 4],
    ) -> Town {
        let scene = StaticScene::build(&buildings, &obstacles, bounds);
        Town {
            name,
            style,
            nodes: Vec::new(),
            node_grid: (0, 0),
            roads: Vec::new(),
            lane_edges: Vec::new(),
            out_edges: Vec::new(),
            junction_half: Vec::new(),
            buildings,
            obstacles,
            crossings: Vec::new(),
            walk: WalkGraph::default(),
            bounds,
            scene,
            network: None,
        }
    }

    pub fn is_seen(name: &str) -> bool {
        SEEN_TOWNS.contains(&name)
    }

    /// World position of lane `lane` (0 = nearest the centre line) at distance `s` along edge `e`,
    /// measured from the edge's stop line at its start.
    pub fn lane_point(&self, e: usize, lane: u8, s: f32) -> Vec3 {
        let edge = &self.lane_edges[e];
        let road = &self.roads[edge.road];
        let start = self.lane_start(e);
        let right = [edge.dir[1], -edge.dir[0]];
        let off = road.lane_width * (lane as f32 + 0.5);
        Vec3::new(
            start[0] + edge.dir[0] * s + right[0] * off,
            start[1] + edge.dir[1] * s + right[1] * off,
            0.0,
        )
    }

    /// Where the edge leaves the junction box of its start node (on the road's centre line).
    fn lane_start(&self, e: usize) -> [f32; 2] {
        let edge = &self.lane_edges[e];
        let a = self.nodes[edge.from];
        let clear = self.junction_clearance(edge.from, edge.dir);
        [a[0] + edge.dir[0] * clear, a[1] + edge.dir[1] * clear]
    }

    fn junction_clearance(&self, n: usize, dir: [f32; 2]) -> f32 {
        let h = self.junction_half[n];
        // Leave the box plus room for the crossing.
        h[0] * dir[0].abs() + h[1] * dir[1].abs() + 1.0
    }

    /// Drivable length of an edge between its two stop lines.
    pub fn edge_length(&self, e: usize) -> f32 {
        let edge = &self.lane_edges[e];
        let a = self.nodes[edge.from];
        let b = self.nodes[edge.to];
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        len - self.junction_clearance(edge.from, edge.dir)
            - self.junction_clearance(edge.to, edge.dir)
    }

    pub fn edge_class(&self, e: usize) -> RoadClass {
        self.roads[self.lane_edges[e].road].class
    }

    /// Every driving lane's centre line with its road class, in either road source (a grid
    /// lane runs from stop line to stop line; CARLA's between its junctions), for maps.
    pub fn lane_lines(&self) -> Vec<(Vec<[f32; 2]>, RoadClass)> {
        if let Some(roads) = &self.network {
            return roads
                .drive
                .lanes
                .iter()
                .map(|l| (l.path.points.clone(), l.class))
                .collect();
        }
        (0..self.lane_edges.len())
            .flat_map(|e| {
                (0..self.lane_edges[e].lanes).map(move |lane| {
                    let ends = [0.0, self.edge_length(e)].map(|s| {
                        let p = self.lane_point(e, lane, s);
                        [p.x, p.y]
                    });
                    (ends.to_vec(), self.edge_class(e))
                })
            })
            .collect()
    }

    /// The junctions' centres: the grid's intersections or CARLA's junctions.
    pub fn junction_centres(&self) -> Vec<[f32; 2]> {
        match &self.network {
            Some(roads) => roads.net.junctions.iter().map(|j| j.center).collect(),
            None => self.nodes.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_town_generates_deterministically() {
        for name in ALL_TOWNS {
            let a = Town::generate(name).unwrap();
            let b = Town::generate(name).unwrap();
            assert_eq!(a.buildings.len(), b.buildings.len(), "{name}");
            assert_eq!(a.buildings[0].center, b.buildings[0].center);
            assert!(!a.lane_edges.is_empty() && !a.walk.nodes.is_empty());
            assert!(
                a.buildings.len() > 5,
                "{name} has {} buildings",
                a.buildings.len()
            );
            for e in 0..a.lane_edges.len() {
                assert!(a.edge_length(e) > 10.0, "{name} edge {e}");
            }
        }
    }

    #[test]
    fn towns_differ_in_character() {
        let t10 = Town::generate("Town10HD").unwrap();
        let t07 = Town::generate("Town07").unwrap();
        let t04 = Town::generate("Town04").unwrap();
        let mean_h = |t: &Town| {
            t.buildings.iter().map(|b| b.half[2] * 2.0).sum::<f32>() / t.buildings.len() as f32
        };
        assert!(mean_h(&t10) > 2.0 * mean_h(&t07));
        assert!(t04.roads.iter().any(|r| r.class == RoadClass::Highway));
        assert!(
            t07.obstacles
                .iter()
                .filter(|o| o.kind == ObstacleKind::Tree)
                .count()
                > 100
        );
    }

    #[test]
    fn unknown_town_is_an_error() {
        let err = Town::generate("Town99").err().unwrap();
        assert!(err.to_string().contains("Town10HD"));
    }

    #[test]
    fn walk_graph_is_connected() {
        for name in ALL_TOWNS {
            let t = Town::generate(name).unwrap();
            let g = &t.walk;
            let start = (0..g.nodes.len())
                .find(|&n| !g.adjacency[n].is_empty())
                .unwrap();
            let mut seen = vec![false; g.nodes.len()];
            let mut stack = vec![start];
            seen[start] = true;
            while let Some(n) = stack.pop() {
                for &(m, _) in &g.adjacency[n] {
                    if !seen[m] {
                        seen[m] = true;
                        stack.push(m);
                    }
                }
            }
            let reachable = seen.iter().filter(|s| **s).count();
            let linked = (0..g.nodes.len())
                .filter(|&n| !g.adjacency[n].is_empty())
                .count();
            assert_eq!(reachable, linked, "{name}");
        }
    }

    #[test]
    fn buildings_stay_off_roads_and_sidewalks() {
        for name in ALL_TOWNS {
            let t = Town::generate(name).unwrap();
            for road in &t.roads {
                let a = t.nodes[road.a];
                let b = t.nodes[road.b];
                let clear = road.half_width + road.sidewalk;
                for bd in &t.buildings {
                    let (lo_x, hi_x) = (bd.center[0] - bd.half[0], bd.center[0] + bd.half[0]);
                    let (lo_y, hi_y) = (bd.center[1] - bd.half[1], bd.center[1] + bd.half[1]);
                    let overlaps = if (a[1] - b[1]).abs() < 1e-3 {
                        hi_x > a[0].min(b[0])
                            && lo_x < a[0].max(b[0])
                            && hi_y > a[1] - clear
                            && lo_y < a[1] + clear
                    } else {
                        hi_y > a[1].min(b[1])
                            && lo_y < a[1].max(b[1])
                            && hi_x > a[0] - clear
                            && lo_x < a[0] + clear
                    };
                    assert!(!overlaps, "{name}: building {bd:?} on road");
                }
            }
        }
    }
}
