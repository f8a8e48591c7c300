//! Triangles for the renderer: the town's static mesh (built once, in spatial chunks for
//! culling) and the actors' figures (built per frame from their poses and attributes).

use crate::geometry::{Pose4, Vec3};
use crate::rng::Rng;
use crate::town::{ObstacleKind, RoadClass, Town};

/// Material flags of a triangle.
pub const LIT_AT_NIGHT: u8 = 1; // emits light when the sun is down (lamps, lit windows)
pub const ALWAYS_LIT: u8 = 2; // emits light day and night (tail lights)
pub const GROUND: u8 = 4; // darkened by wetness
pub const NO_CULL: u8 = 8; // two-sided (flat decals are seen from above only anyway)
pub const NIGHT_ONLY: u8 = 16; // drawn only at night (light pools of lamps and headlights)
pub const DETAIL: u8 = 32; // facade detail, dropped where it would be under a pixel or two

/// One flat-coloured triangle in world space.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    pub p: [Vec3; 3],
    pub normal: Vec3,
    pub color: [f32; 3],
    /// 0 for the static scene, actor index + 1 for actors.
    pub id: u32,
    pub flags: u8,
}

/// A triangle list with helpers to add boxes, quads and blobs.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub tris: Vec<Tri>,
}

pub(super) fn rgb(c: [u8; 3]) -> [f32; 3] {
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
    ]
}

impl Mesh {
    pub(super) fn tri(&mut self, a: Vec3, b: Vec3, c: Vec3, color: [f32; 3], id: u32, flags: u8) {
        let n = (b - a).cross(c - a);
        let len = n.length();
        if len < 1e-9 {
            return;
        }
        self.tris.push(Tri {
            p: [a, b, c],
            normal: n / len,
            color,
            id,
            flags,
        });
    }

    /// A quad a-b-c-d (counter-clockwise seen from its front).
    pub fn quad(&mut self, q: [Vec3; 4], color: [f32; 3], id: u32, flags: u8) {
        self.tri(q[0], q[1], q[2], color, id, flags);
        self.tri(q[0], q[2], q[3], color, id, flags);
    }

    /// A flat rectangle on the ground (z = `z`), axis-aligned, facing up.
    #[allow(clippy::too_many_arguments)]
    pub fn ground_rect(
        &mut self,
        x0: f32,
        y0: f32,
        x1: f32,
        y1: f32,
        z: f32,
        color: [f32; 3],
        flags: u8,
    ) {
        let q = [
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
        ];
        self.quad(q, color, 0, flags | GROUND);
    }

    /// An oriented box: centre, half extents in its own frame, yaw; all six faces unless
    /// `bottom` is false.
    #[allow(clippy::too_many_arguments)]
    pub fn cuboid(
        &mut self,
        frame: &Pose4,
        center: Vec3,
        half: Vec3,
        color: [f32; 3],
        id: u32,
        flags: u8,
        bottom: bool,
    ) {
        let w = |sx: f32, sy: f32, sz: f32| {
            frame.body_to_world(center + Vec3::new(sx * half.x, sy * half.y, sz * half.z))
        };
        let c = [
            w(-1., -1., -1.),
            w(1., -1., -1.),
            w(1., 1., -1.),
            w(-1., 1., -1.),
            w(-1., -1., 1.),
            w(1., -1., 1.),
            w(1., 1., 1.),
            w(-1., 1., 1.),
        ];
        self.quad([c[4], c[5], c[6], c[7]], color, id, flags); // top
        self.quad([c[0], c[1], c[5], c[4]], color, id, flags); // -y
        self.quad([c[1], c[2], c[6], c[5]], color, id, flags); // +x
        self.quad([c[2], c[3], c[7], c[6]], color, id, flags); // +y
        self.quad([c[3], c[0], c[4], c[7]], color, id, flags); // -x
        if bottom {
            self.quad([c[3], c[2], c[1], c[0]], color, id, flags);
        }
    }

    /// A low-poly blob (an octahedron stretched to `half`), for canopies and heads.
    pub fn blob(&mut self, center: Vec3, half: Vec3, color: [f32; 3], id: u32) {
        let px = center + Vec3::new(half.x, 0.0, 0.0);
        let nx = center - Vec3::new(half.x, 0.0, 0.0);
        let py = center + Vec3::new(0.0, half.y, 0.0);
        let ny = center - Vec3::new(0.0, half.y, 0.0);
        let pz = center + Vec3::new(0.0, 0.0, half.z);
        let nz = center - Vec3::new(0.0, 0.0, half.z);
        for (a, b) in [(px, py), (py, nx), (nx, ny), (ny, px)] {
            self.tri(a, b, pz, color, id, 0);
            self.tri(b, a, nz, color, id, 0);
        }
    }

    pub fn extend(&mut self, other: &Mesh) {
        self.tris.extend_from_slice(&other.tris);
    }
}

/// A cell of the static mesh with its bounds, for frustum and distance culling.
pub struct MeshChunk {
    pub min: Vec3,
    pub max: Vec3,
    pub mesh: Mesh,
    /// Street lamp heads in this chunk (for light pools at night).
    pub lamps: Vec<Vec3>,
}

pub struct StaticMesh {
    pub chunks: Vec<MeshChunk>,
    pub triangles: usize,
}

const CHUNK: f32 = 40.0;

pub(super) const ASPHALT: [f32; 3] = [0.22, 0.22, 0.24];
pub(super) const HIGHWAY: [f32; 3] = [0.25, 0.25, 0.27];
pub(super) const SIDEWALK: [f32; 3] = [0.58, 0.56, 0.53];
pub(super) const MARKING: [f32; 3] = [0.92, 0.92, 0.88];
pub(super) const YELLOW_LINE: [f32; 3] = [0.9, 0.75, 0.2];
const TRUNK: [f32; 3] = [0.35, 0.25, 0.16];
const POLE: [f32; 3] = [0.35, 0.36, 0.38];

impl StaticMesh {
    /// Builds the triangles of a town's roads, markings, crossings, sidewalks, buildings
    /// (with window bands) and street furniture, binned into chunks.
    pub fn build(town: &Town) -> Self {
        let mut all = Mesh::default();
        let mut lamps = Vec::new();
        match &town.network {
            Some(roads) => super::network_mesh::network_ground(roads, &town.walk, &mut all),
            None => roads_and_markings(town, &mut all),
        }
        buildings(town, &mut all);
        for o in &town.obstacles {
            let base = Pose4::new(o.position[0], o.position[1], 0.0, 0.0);
            match o.kind {
                ObstacleKind::Pole => {
                    let h = o.height;
                    all.cuboid(
                        &base,
                        Vec3::new(0.0, 0.0, h * 0.5),
                        Vec3::new(0.08, 0.08, h * 0.5),
                        POLE,
                        0,
                        0,
                        false,
                    );
                    let head = Vec3::new(0.0, 0.0, h + 0.1);
                    all.cuboid(
                        &base,
                        head,
                        Vec3::new(0.35, 0.2, 0.1),
                        [1.0, 0.86, 0.55],
                        0,
                        LIT_AT_NIGHT,
                        true,
                    );
                    lamps.push(Vec3::new(o.position[0], o.position[1], h));
                    light_pool(&mut all, o.position, 0.06);
                }
                ObstacleKind::Tree => {
                    let th = o.trunk_height();
                    all.cuboid(
                        &base,
                        Vec3::new(0.0, 0.0, th * 0.5),
                        Vec3::new(o.radius, o.radius, th * 0.5),
                        TRUNK,
                        0,
                        0,
                        false,
                    );
                    let shade = 0.8
                        + 0.4 * ((o.position[0] * 0.37 + o.position[1] * 0.11).sin() * 0.5 + 0.5);
                    let green = [0.18 * shade, 0.42 * shade, 0.16 * shade];
                    let c = Vec3::new(o.position[0], o.position[1], o.canopy_center());
                    all.blob(c, Vec3::new(o.canopy, o.canopy, o.canopy * 0.9), green, 0);
                }
            }
        }
        Self::bin(all, lamps, town.bounds)
    }

    /// A static mesh of hand-made triangles (tests, custom scenes).
    pub fn from_mesh(mesh: Mesh, bounds: [f32; 4]) -> Self {
        Self::bin(mesh, Vec::new(), bounds)
    }

    fn bin(all: Mesh, lamps: Vec<Vec3>, bounds: [f32; 4]) -> Self {
        let nx = (((bounds[2] - bounds[0]) / CHUNK).ceil() as usize).max(1);
        let ny = (((bounds[3] - bounds[1]) / CHUNK).ceil() as usize).max(1);
        let cell = |p: Vec3| {
            let i = (((p.x - bounds[0]) / CHUNK).floor().max(0.0) as usize).min(nx - 1);
            let j = (((p.y - bounds[1]) / CHUNK).floor().max(0.0) as usize).min(ny - 1);
            j * nx + i
        };
        let mut chunks: Vec<MeshChunk> = (0..nx * ny)
            .map(|_| MeshChunk {
                min: Vec3::splat(f32::INFINITY),
                max: Vec3::splat(f32::NEG_INFINITY),
                mesh: Mesh::default(),
                lamps: Vec::new(),
            })
            .collect();
        let triangles = all.tris.len();
        for t in all.tris {
            let centroid = (t.p[0] + t.p[1] + t.p[2]) / 3.0;
            let ch = &mut chunks[cell(centroid)];
            for p in t.p {
                ch.min = ch.min.min(p);
                ch.max = ch.max.max(p);
            }
            ch.mesh.tris.push(t);
        }
        for l in lamps {
            chunks[cell(l)].lamps.push(l);
        }
        chunks.retain(|c| !c.mesh.tris.is_empty());
        Self { chunks, triangles }
    }
}

/// A warm octagon of lamp light on the ground, drawn at night only.
fn light_pool(m: &mut Mesh, at: [f32; 2], z: f32) {
    let r = 6.0;
    let c = Vec3::new(at[0], at[1], z);
    let pts: Vec<Vec3> = (0..8)
        .map(|k| {
            let a = k as f32 * std::f32::consts::TAU / 8.0;
            Vec3::new(at[0] + r * a.cos(), at[1] + r * a.sin(), z)
        })
        .collect();
    for k in 0..8 {
        m.tri(
            c,
            pts[k],
            pts[(k + 1) % 8],
            [0.34, 0.29, 0.2],
            0,
            NIGHT_ONLY | LIT_AT_NIGHT | NO_CULL,
        );
    }
}

fn roads_and_markings(town: &Town, m: &mut Mesh) {
    // Junction boxes first, then road bodies, sidewalks, lane lines and crossings just above.
    for (n, p) in town.nodes.iter().enumerate() {
        let h = town.junction_half[n];
        m.ground_rect(
            p[0] - h[0],
            p[1] - h[1],
            p[0] + h[0],
            p[1] + h[1],
            0.02,
            ASPHALT,
            0,
        );
    }
    for road in &town.roads {
        let a = town.nodes[road.a];
        let b = town.nodes[road.b];
        let horizontal = (a[1] - b[1]).abs() < 1e-3;
        let hw = road.half_width;
        let color = if road.class == RoadClass::Highway {
            HIGHWAY
        } else {
            ASPHALT
        };
        let (ha, hb) = (town.junction_half[road.a], town.junction_half[road.b]);
        let sw = road.sidewalk;
        if horizontal {
            let (x0, x1) = (a[0].min(b[0]) + ha[0], a[0].max(b[0]) - hb[0]);
            m.ground_rect(x0, a[1] - hw, x1, a[1] + hw, 0.02, color, 0);
            m.ground_rect(
                x0 - ha[0],
                a[1] + hw,
                x1 + hb[0],
                a[1] + hw + sw,
                0.12,
                SIDEWALK,
                0,
            );
            m.ground_rect(
                x0 - ha[0],
                a[1] - hw - sw,
                x1 + hb[0],
                a[1] - hw,
                0.12,
                SIDEWALK,
                0,
            );
            lane_lines(
                m,
                road.lanes_per_dir,
                road.lane_width,
                [x0, a[1]],
                [x1, a[1]],
                [0.0, 1.0],
            );
        } else {
            let (y0, y1) = (a[1].min(b[1]) + ha[1], a[1].max(b[1]) - hb[1]);
            m.ground_rect(a[0] - hw, y0, a[0] + hw, y1, 0.02, color, 0);
            m.ground_rect(
                a[0] + hw,
                y0 - ha[1],
                a[0] + hw + sw,
                y1 + hb[1],
                0.12,
                SIDEWALK,
                0,
            );
            m.ground_rect(
                a[0] - hw - sw,
                y0 - ha[1],
                a[0] - hw,
                y1 + hb[1],
                0.12,
                SIDEWALK,
                0,
            );
            lane_lines(
                m,
                road.lanes_per_dir,
                road.lane_width,
                [a[0], y0],
                [a[0], y1],
                [1.0, 0.0],
            );
        }
    }
    for c in &town.crossings {
        // Zebra stripes across the road.
        let along_x = c.half[0] > c.half[1];
        let len = if along_x { c.half[0] } else { c.half[1] } * 2.0;
        let stripes = (len / 1.0).floor() as i32;
        for k in 0..stripes {
            let s = -len * 0.5 + (k as f32 + 0.25) * 1.0;
            if along_x {
                m.ground_rect(
                    c.center[0] + s,
                    c.center[1] - c.half[1],
                    c.center[0] + s + 0.5,
                    c.center[1] + c.half[1],
                    0.04,
                    MARKING,
                    0,
                );
            } else {
                m.ground_rect(
                    c.center[0] - c.half[0],
                    c.center[1] + s,
                    c.center[0] + c.half[0],
                    c.center[1] + s + 0.5,
                    0.04,
                    MARKING,
                    0,
                );
            }
        }
    }
}

/// The centre line (yellow) and dashed lane lines of one road segment from `a` to `b`;
/// `normal` points across the road.
fn lane_lines(
    m: &mut Mesh,
    lanes: u8,
    lane_width: f32,
    a: [f32; 2],
    b: [f32; 2],
    normal: [f32; 2],
) {
    let line = |m: &mut Mesh, off: f32, s0: f32, s1: f32, w: f32, color: [f32; 3]| {
        let d = [b[0] - a[0], b[1] - a[1]];
        let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-3);
        let u = [d[0] / len, d[1] / len];
        let p = |s: f32, o: f32| {
            Vec3::new(
                a[0] + u[0] * s + normal[0] * o,
                a[1] + u[1] * s + normal[1] * o,
                0.03,
            )
        };
        m.quad(
            [
                p(s0, off - w),
                p(s1, off - w),
                p(s1, off + w),
                p(s0, off + w),
            ],
            color,
            0,
            GROUND | NO_CULL | DETAIL,
        );
    };
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    line(m, 0.0, 0.0, len, 0.08, YELLOW_LINE);
    for k in 1..lanes {
        let off = k as f32 * lane_width;
        let mut s = 1.0;
        while s + 3.0 < len {
            line(m, off, s, s + 3.0, 0.06, MARKING);
            line(m, -off, s, s + 3.0, 0.06, MARKING);
            s += 9.0;
        }
    }
}

fn buildings(town: &Town, m: &mut Mesh) {
    let identity = Pose4::default();
    for (k, b) in town.buildings.iter().enumerate() {
        let color = rgb(b.color);
        let c = Vec3::new(b.center[0], b.center[1], b.center[2]);
        let h = Vec3::new(b.half[0], b.half[1], b.half[2]);
        m.cuboid(&identity, c, h, color, 0, 0, false);
        // Window bands: one glass strip per floor on each face, some lit at night.
        let mut rng = Rng::stream(k as u64, &town.name);
        let floors = ((h.z * 2.0 - 1.0) / 3.2).floor().clamp(0.0, 14.0) as usize;
        let glass = [0.16, 0.2, 0.27];
        let lit = [1.0, 0.85, 0.55];
        for f in 0..floors {
            let z0 = 1.2 + f as f32 * 3.2;
            let z1 = z0 + 1.5;
            let night = rng.chance(0.35);
            let (col, flags) = if night {
                (lit, LIT_AT_NIGHT | DETAIL)
            } else {
                (glass, DETAIL)
            };
            let e = 0.04;
            let (x0, x1, y0, y1) = (c.x - h.x, c.x + h.x, c.y - h.y, c.y + h.y);
            let ix = h.x * 0.1;
            let iy = h.y * 0.1;
            let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
            m.quad(
                [
                    v(x0 + ix, y0 - e, z0),
                    v(x1 - ix, y0 - e, z0),
                    v(x1 - ix, y0 - e, z1),
                    v(x0 + ix, y0 - e, z1),
                ],
                col,
                0,
                flags,
            );
            m.quad(
                [
                    v(x1 - ix, y1 + e, z0),
                    v(x0 + ix, y1 + e, z0),
                    v(x0 + ix, y1 + e, z1),
                    v(x1 - ix, y1 + e, z1),
                ],
                col,
                0,
                flags,
            );
            m.quad(
                [
                    v(x1 + e, y0 + iy, z0),
                    v(x1 + e, y1 - iy, z0),
                    v(x1 + e, y1 - iy, z1),
                    v(x1 + e, y0 + iy, z1),
                ],
                col,
                0,
                flags,
            );
            m.quad(
                [
                    v(x0 - e, y1 - iy, z0),
                    v(x0 - e, y0 + iy, z0),
                    v(x0 - e, y0 + iy, z1),
                    v(x0 - e, y1 - iy, z1),
                ],
                col,
                0,
                flags,
            );
        }
    }
}
