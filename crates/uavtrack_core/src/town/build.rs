//! Building a town's layout: crossings, the pedestrian walk graph, buildings on their lots and
//! street furniture along the roads.

use super::{Building, Crossing, Obstacle, ObstacleKind, Road, RoadClass, TownStyle, WalkGraph};
use crate::rng::Rng;

/// A street tree: trunk clear of people's heads, canopy above.
pub(super) fn tree(rng: &mut Rng, position: [f32; 2], canopy: (f32, f32), radius: f32) -> Obstacle {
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

pub(super) fn build_crossings(
    nodes: &[[f32; 2]],
    roads: &[Road],
    jh: &[[f32; 2]],
) -> Vec<Crossing> {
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
pub(super) fn build_walk_graph(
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
pub(super) fn keep_largest_component(g: &mut WalkGraph) {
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

/// The facades' palette, in every town of either road source.
pub(super) const FACADES: [[u8; 3]; 8] = [
    [196, 180, 150],
    [170, 120, 95],
    [150, 150, 155],
    [210, 205, 190],
    [120, 110, 100],
    [185, 160, 130],
    [95, 105, 120],
    [200, 190, 170],
];

pub(super) fn build_buildings(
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
                        color: *rng.pick(&FACADES),
                    });
                }
            }
        }
    }
    out
}

#[allow(clippy::too_many_arguments)]
pub(super) fn build_obstacles(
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
