//! The eight procedural towns: a road grid with lanes, intersections, sidewalks and crossings,
//! buildings and street furniture, generated deterministically from the town's name.

use crate::error::{CoreError, Result};
use crate::geometry::Vec3;
use crate::rng::Rng;
use crate::scene::StaticScene;
use serde::Serialize;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

pub const SEEN_TOWNS: [&str; 5] = ["Town02", "Town05", "Town06", "Town07", "Town10HD"];
pub const UNSEEN_TOWNS: [&str; 3] = ["Town01", "Town03", "Town04"];
pub const ALL_TOWNS: [&str; 8] = [
    "Town01", "Town02", "Town03", "Town04", "Town05", "Town06", "Town07", "Town10HD",
];

/// What a road is for; sets its lanes, width and speed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RoadClass {
    Local,
    Arterial,
    Highway,
    Rural,
}

impl RoadClass {
    fn lanes_per_dir(self) -> u8 {
        match self {
            RoadClass::Local | RoadClass::Rural => 1,
            RoadClass::Arterial => 2,
            RoadClass::Highway => 3,
        }
    }
    fn lane_width(self) -> f32 {
        match self {
            RoadClass::Rural => 3.0,
            RoadClass::Local => 3.4,
            RoadClass::Arterial => 3.5,
            RoadClass::Highway => 3.75,
        }
    }
    /// Speed range (m/s) of vehicles on this class.
    pub fn speed_range(self) -> (f32, f32) {
        match self {
            RoadClass::Rural => (7.0, 10.0),
            RoadClass::Local => (8.0, 11.0),
            RoadClass::Arterial => (10.0, 14.0),
            RoadClass::Highway => (20.0, 26.0),
        }
    }
    pub fn walkable(self) -> bool {
        self != RoadClass::Highway
    }
}

/// The parameters that give a town its character.
#[derive(Clone, Debug, Serialize)]
pub struct TownStyle {
    pub nodes_x: usize,
    pub nodes_y: usize,
    pub block_x: (f32, f32),
    pub block_y: (f32, f32),
    pub inner: RoadClass,
    /// Class of the middle roads (a downtown's arterials).
    pub main: RoadClass,
    /// Class of the border ring (a highway loop where CARLA's namesake has one).
    pub ring: RoadClass,
    pub sidewalk: f32,
    pub setback: (f32, f32),
    pub lot_frontage: (f32, f32),
    pub building_height: (f32, f32),
    /// Exponent > 1 skews heights low with a few towers.
    pub height_skew: f32,
    pub building_density: f32,
    pub tree_spacing: Option<f32>,
    pub pole_spacing: f32,
    /// Trees scattered inside blocks (rural parts).
    pub field_trees: usize,
}

/// The styles of the eight towns, after the character of CARLA's namesakes.
pub fn town_style(name: &str) -> Result<TownStyle> {
    use RoadClass::*;
    let s = |nodes: (usize, usize),
             bx: (f32, f32),
             by: (f32, f32),
             (inner, main, ring): (RoadClass, RoadClass, RoadClass),
             sidewalk: f32,
             heights: (f32, f32, f32),
             density: f32,
             trees: Option<f32>,
             field_trees: usize| TownStyle {
        nodes_x: nodes.0,
        nodes_y: nodes.1,
        block_x: bx,
        block_y: by,
        inner,
        main,
        ring,
        sidewalk,
        setback: (1.0, 4.0),
        lot_frontage: (12.0, 24.0),
        building_height: (heights.0, heights.1),
        height_skew: heights.2,
        building_density: density,
        tree_spacing: trees,
        pole_spacing: 24.0,
        field_trees,
    };
    Ok(match name {
        // Small grid town with low houses.
        "Town01" => s(
            (5, 4),
            (70.0, 90.0),
            (70.0, 90.0),
            (Local, Local, Local),
            2.5,
            (5.0, 14.0, 1.5),
            0.8,
            Some(22.0),
            0,
        ),
        // The smallest: tight blocks, narrow streets.
        "Town02" => s(
            (4, 4),
            (50.0, 65.0),
            (50.0, 65.0),
            (Local, Local, Local),
            2.0,
            (4.0, 11.0, 1.2),
            0.85,
            Some(20.0),
            0,
        ),
        // Large dense downtown with arterials and towers.
        "Town03" => s(
            (5, 5),
            (65.0, 90.0),
            (65.0, 90.0),
            (Local, Arterial, Arterial),
            3.0,
            (8.0, 50.0, 2.2),
            0.9,
            Some(26.0),
            0,
        ),
        // A small town inside a highway loop.
        "Town04" => s(
            (4, 4),
            (85.0, 110.0),
            (85.0, 110.0),
            (Local, Local, Highway),
            2.5,
            (5.0, 20.0, 1.6),
            0.6,
            Some(24.0),
            20,
        ),
        // Multi-lane avenues everywhere.
        "Town05" => s(
            (5, 5),
            (70.0, 90.0),
            (70.0, 90.0),
            (Arterial, Arterial, Arterial),
            3.0,
            (10.0, 35.0, 1.5),
            0.85,
            Some(24.0),
            0,
        ),
        // Long straight highways with sparse development.
        "Town06" => s(
            (4, 3),
            (140.0, 190.0),
            (90.0, 120.0),
            (Arterial, Arterial, Highway),
            2.5,
            (5.0, 15.0, 1.3),
            0.4,
            Some(30.0),
            30,
        ),
        // Rural village: narrow irregular roads, barns, many trees.
        "Town07" => s(
            (5, 5),
            (40.0, 110.0),
            (40.0, 110.0),
            (Rural, Rural, Rural),
            2.0,
            (3.0, 9.0, 1.0),
            0.3,
            Some(12.0),
            120,
        ),
        // Dense modern downtown, wide sidewalks, tall buildings.
        "Town10HD" => s(
            (4, 4),
            (60.0, 80.0),
            (60.0, 80.0),
            (Arterial, Arterial, Arterial),
            4.0,
            (15.0, 70.0, 2.0),
            0.95,
            Some(18.0),
            0,
        ),
        _ => {
            return Err(CoreError::UnknownTown {
                name: name.to_string(),
                expected: ALL_TOWNS.join(", "),
            })
        }
    })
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

/// A street tree: trunk clear of people's heads, canopy above.
fn tree(rng: &mut Rng, position: [f32; 2], canopy: (f32, f32), radius: f32) -> Obstacle {
    let canopy = rng.range(canopy.0, canopy.1);
    let trunk = rng.range(2.6, 4.0);
    Obstacle {
        kind: ObstacleKind::Tree,
        position,
        height: trunk + 1.8 * canopy,
        radius,
        canopy,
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
        })
    }

    /// The town from a process-wide cache: each town is generated once and shared by all worlds.
    pub fn get(name: &str) -> Result<Arc<Town>> {
        static CACHE: OnceLock<Mutex<HashMap<String, Arc<Town>>>> = OnceLock::new();
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        if let Some(t) = cache.lock().unwrap_or_else(|e| e.into_inner()).get(name) {
            return Ok(t.clone());
        }
        let town = Arc::new(Town::generate(name)?);
        let mut guard = cache.lock().unwrap_or_else(|e| e.into_inner());
        Ok(guard.entry(name.to_string()).or_insert(town).clone())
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

    pub fn total_lane_length(&self) -> f32 {
        (0..self.lane_edges.len())
            .map(|e| self.edge_length(e))
            .sum()
    }
}

fn build_crossings(nodes: &[[f32; 2]], roads: &[Road], jh: &[[f32; 2]]) -> Vec<Crossing> {
    let mut out = Vec::new();
    for road in roads.iter().filter(|r| r.class.walkable()) {
        for (n, other) in [(road.a, road.b), (road.b, road.a)] {
            let p = nodes[n];
            let q = nodes[other];
            let horizontal = (q[1] - p[1]).abs() < 1e-3;
            let sign = if horizontal {
                (q[0] - p[0]).signum()
            } else {
                (q[1] - p[1]).signum()
            };
            if horizontal {
                let cx = p[0] + sign * (jh[n][0] + 1.5);
                out.push(Crossing {
                    center: [cx, p[1]],
                    half: [1.5, road.half_width],
                });
            } else {
                let cy = p[1] + sign * (jh[n][1] + 1.5);
                out.push(Crossing {
                    center: [p[0], cy],
                    half: [road.half_width, 1.5],
                });
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn build_walk_graph(
    nodes: &[[f32; 2]],
    nx: usize,
    ny: usize,
    roads: &[Road],
    jh: &[[f32; 2]],
    col_class: &[RoadClass],
    row_class: &[RoadClass],
    style: &TownStyle,
) -> WalkGraph {
    // Four corners per intersection, quadrant q: 0 = (+x,+y), 1 = (-x,+y), 2 = (-x,-y), 3 = (+x,-y).
    let sw = style.sidewalk;
    let mut g = WalkGraph::default();
    for (k, p) in nodes.iter().enumerate() {
        for (sx, sy) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)] {
            g.nodes.push([
                p[0] + sx * (jh[k][0] + sw * 0.5),
                p[1] + sy * (jh[k][1] + sw * 0.5),
            ]);
        }
    }
    g.adjacency = vec![Vec::new(); g.nodes.len()];
    let link = |g: &mut WalkGraph, a: usize, b: usize, crossing: bool| {
        g.adjacency[a].push((b, crossing));
        g.adjacency[b].push((a, crossing));
    };
    let corner = |n: usize, q: usize| n * 4 + q;
    // Sidewalks along roads: both sides, between the facing corners.
    for road in roads.iter().filter(|r| r.class.walkable()) {
        let (a, b) = (road.a, road.b);
        let horizontal = (nodes[b][1] - nodes[a][1]).abs() < 1e-3;
        if horizontal {
            // a is west of b.
            link(&mut g, corner(a, 0), corner(b, 1), false);
            link(&mut g, corner(a, 3), corner(b, 2), false);
        } else {
            link(&mut g, corner(a, 0), corner(b, 3), false);
            link(&mut g, corner(a, 1), corner(b, 2), false);
        }
    }
    // At each junction, per arm: a crossing where a walkable arm exists, a continuous
    // sidewalk where no arm exists, nothing across a highway.
    for (j, row) in row_class.iter().enumerate() {
        for (i, col) in col_class.iter().enumerate() {
            let n = j * nx + i;
            let arms = [
                (i + 1 < nx, *row, (0, 3)), // east arm, flanked by corners 0 and 3
                (j + 1 < ny, *col, (0, 1)), // north arm
                (i > 0, *row, (1, 2)),      // west arm
                (j > 0, *col, (2, 3)),      // south arm
            ];
            for (exists, class, (qa, qb)) in arms {
                if !exists || class.walkable() {
                    link(&mut g, corner(n, qa), corner(n, qb), exists);
                }
            }
        }
    }
    keep_largest_component(&mut g);
    g
}

/// Corners cut off by highways form islands; pedestrians live on the largest connected part.
fn keep_largest_component(g: &mut WalkGraph) {
    let n = g.nodes.len();
    let mut comp = vec![usize::MAX; n];
    let mut sizes = Vec::new();
    for start in 0..n {
        if comp[start] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        let mut stack = vec![start];
        comp[start] = id;
        let mut size = 0;
        while let Some(k) = stack.pop() {
            size += 1;
            for &(m, _) in &g.adjacency[k] {
                if comp[m] == usize::MAX {
                    comp[m] = id;
                    stack.push(m);
                }
            }
        }
        sizes.push(size);
    }
    let best = (0..sizes.len())
        .max_by_key(|&i| (sizes[i], usize::MAX - i))
        .unwrap_or(0);
    for (adjacency, c) in g.adjacency.iter_mut().zip(&comp) {
        if *c != best {
            adjacency.clear();
        }
    }
}

fn build_buildings(
    rng: &mut Rng,
    xs: &[f32],
    ys: &[f32],
    col_class: &[RoadClass],
    row_class: &[RoadClass],
    style: &TownStyle,
) -> Vec<Building> {
    let edge = |c: RoadClass| {
        c.lanes_per_dir() as f32 * c.lane_width() + if c.walkable() { style.sidewalk } else { 2.0 }
    };
    let palette: [[u8; 3]; 8] = [
        [196, 180, 150],
        [170, 120, 95],
        [150, 150, 155],
        [210, 205, 190],
        [120, 110, 100],
        [185, 160, 130],
        [95, 105, 120],
        [200, 190, 170],
    ];
    let mut out = Vec::new();
    for j in 0..ys.len() - 1 {
        for i in 0..xs.len() - 1 {
            let x0 = xs[i] + edge(col_class[i]);
            let x1 = xs[i + 1] - edge(col_class[i + 1]);
            let y0 = ys[j] + edge(row_class[j]);
            let y1 = ys[j + 1] - edge(row_class[j + 1]);
            let setback = rng.range(style.setback.0, style.setback.1);
            let (bx0, bx1, by0, by1) = (x0 + setback, x1 - setback, y0 + setback, y1 - setback);
            let (w, h) = (bx1 - bx0, by1 - by0);
            if w < 8.0 || h < 8.0 {
                continue;
            }
            let frontage = rng.range(style.lot_frontage.0, style.lot_frontage.1);
            let nxl = (w / frontage).round().max(1.0) as usize;
            let nyl = (h / 18.0).round().clamp(1.0, 6.0) as usize;
            let (lw, lh) = (w / nxl as f32, h / nyl as f32);
            for ly in 0..nyl {
                for lx in 0..nxl {
                    let perimeter = lx == 0 || ly == 0 || lx + 1 == nxl || ly + 1 == nyl;
                    let p = if perimeter {
                        style.building_density
                    } else {
                        style.building_density * 0.5
                    };
                    if !rng.chance(p) {
                        continue;
                    }
                    let gap = rng.range(0.6, 2.0);
                    let hw = (lw * 0.5 - gap).max(2.0);
                    let hh = (lh * 0.5 - gap).max(2.0);
                    let t = rng.f32().powf(style.height_skew);
                    let height = style.building_height.0
                        + t * (style.building_height.1 - style.building_height.0);
                    out.push(Building {
                        center: [
                            bx0 + lw * (lx as f32 + 0.5),
                            by0 + lh * (ly as f32 + 0.5),
                            height * 0.5,
                        ],
                        half: [hw, hh, height * 0.5],
                        color: *rng.pick(&palette),
                    });
                }
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
fn build_obstacles(
    rng: &mut Rng,
    nodes: &[[f32; 2]],
    roads: &[Road],
    jh: &[[f32; 2]],
    buildings: &[Building],
    xs: &[f32],
    ys: &[f32],
    style: &TownStyle,
) -> Vec<Obstacle> {
    let mut out = Vec::new();
    for road in roads {
        let a = nodes[road.a];
        let b = nodes[road.b];
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt();
        let dir = [d[0] / len, d[1] / len];
        let normal = [-dir[1], dir[0]];
        let clear_a = jh[road.a][0] * dir[0].abs() + jh[road.a][1] * dir[1].abs() + 5.0;
        let clear_b = jh[road.b][0] * dir[0].abs() + jh[road.b][1] * dir[1].abs() + 5.0;
        let usable = len - clear_a - clear_b;
        if usable <= 0.0 {
            continue;
        }
        // Poles just inside the curb, alternating sides.
        let curb = road.half_width + 0.3;
        let n_poles = (usable / style.pole_spacing).floor() as usize + 1;
        for k in 0..n_poles {
            let s = clear_a + usable * (k as f32 + 0.5) / n_poles as f32;
            let side = if k % 2 == 0 { 1.0 } else { -1.0 };
            out.push(Obstacle {
                kind: ObstacleKind::Pole,
                position: [
                    a[0] + dir[0] * s + normal[0] * curb * side,
                    a[1] + dir[1] * s + normal[1] * curb * side,
                ],
                height: rng.range(6.0, 8.0),
                radius: 0.12,
                canopy: 0.0,
            });
        }
        if let Some(spacing) = style.tree_spacing.filter(|_| road.class.walkable()) {
            let offset = road.half_width + 0.45;
            for side in [1.0f32, -1.0] {
                let mut s = clear_a + rng.range(2.0, spacing);
                while s < len - clear_b {
                    let position = [
                        a[0] + dir[0] * s + normal[0] * offset * side,
                        a[1] + dir[1] * s + normal[1] * offset * side,
                    ];
                    out.push(tree(rng, position, (1.3, 2.2), 0.18));
                    s += spacing * rng.range(0.8, 1.3);
                }
            }
        }
    }
    // Trees in the open parts of blocks (fields, parks), away from buildings and roads.
    let mut placed = 0;
    let mut tries = 0;
    while placed < style.field_trees && tries < style.field_trees * 30 {
        tries += 1;
        let i = rng.below(xs.len() - 1);
        let j = rng.below(ys.len() - 1);
        let p = [
            rng.range(xs[i] + 16.0, xs[i + 1] - 16.0),
            rng.range(ys[j] + 16.0, ys[j + 1] - 16.0),
        ];
        let clear = buildings.iter().all(|bd| {
            (p[0] - bd.center[0]).abs() > bd.half[0] + 4.0
                || (p[1] - bd.center[1]).abs() > bd.half[1] + 4.0
        });
        if clear {
            out.push(tree(rng, p, (1.8, 3.2), 0.25));
            placed += 1;
        }
    }
    out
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
