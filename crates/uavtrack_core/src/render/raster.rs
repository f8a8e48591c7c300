//! A z-buffered triangle rasterizer: triangles are transformed, clipped at the near plane and
//! projected once per frame, then filled band by band (rows in parallel over rayon) with
//! edge functions and perspective-correct depth.

use super::mesh::{Tri, NO_CULL};
use crate::geometry::{CameraPose, Vec3};
use rayon::prelude::*;

/// Pinhole view of a render target.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub cam: CameraPose,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: usize,
    pub height: usize,
    pub near: f32,
    pub far: f32,
}

/// A triangle in screen space, ready to fill.
#[derive(Clone, Copy, Debug)]
pub struct ScreenTri {
    edges: Edges,
    pub color: [u8; 3],
    pub id: u32,
    ymin: usize,
    ymax: usize,
}

/// What the fill needs of a triangle's edges and depth, set up once when it is projected
/// (not again in every band, nor in the fill's loop, where its divisions would stall rows).
#[derive(Clone, Copy, Debug)]
struct Edges {
    /// Each edge bounds x on a row at x = -(B y + C) / A, held as (B, C, -1 / A): from the
    /// left where A > 0, from the right where A < 0. A triangle with area has one or two of
    /// each; unused slots hold bounds that never bind (x >= 0 on the left, x <= width on the
    /// right).
    left: [(f32, f32, f32); 2],
    right: [(f32, f32, f32); 2],
    /// A horizontal edge (A = 0; at most one) as (B, C): it bounds the rows instead.
    flat: Option<(f32, f32)>,
    /// 1/z is affine on screen: iz(x, y) = gx * x + gy * y + g0.
    gx: f32,
    gy: f32,
    g0: f32,
}

impl Edges {
    /// From the corners' screen x, y and reciprocal depth, wound so that inside means all
    /// edge functions >= 0, on a target `wf` pixels wide.
    fn new(x: [f32; 3], y: [f32; 3], iz: [f32; 3], wf: f32) -> Self {
        let [x0, x1, x2] = x;
        let [yv0, yv1, yv2] = y;
        let area = (x1 - x0) * (yv2 - yv0) - (yv1 - yv0) * (x2 - x0);
        let inv_area = 1.0 / area;
        // Edge functions e_i(x, y) = A_i x + B_i y + C_i, opposite vertex i.
        let a = [yv1 - yv2, yv2 - yv0, yv0 - yv1];
        let b = [x2 - x1, x0 - x2, x1 - x0];
        let c = [
            x1 * yv2 - x2 * yv1,
            x2 * yv0 - x0 * yv2,
            x0 * yv1 - x1 * yv0,
        ];
        let mut left = [(0.0f32, 0.0f32, 0.0f32); 2];
        let mut right = [(0.0f32, wf, 1.0f32); 2];
        let (mut nl, mut nr) = (0, 0);
        let mut flat = None;
        for i in 0..3 {
            if a[i] > 0.0 && nl < 2 {
                left[nl] = (b[i], c[i], -1.0 / a[i]);
                nl += 1;
            } else if a[i] < 0.0 && nr < 2 {
                right[nr] = (b[i], c[i], -1.0 / a[i]);
                nr += 1;
            } else if a[i] == 0.0 {
                flat = Some((b[i], c[i]));
            }
        }
        Self {
            left,
            right,
            flat,
            gx: (a[0] * iz[0] + a[1] * iz[1] + a[2] * iz[2]) * inv_area,
            gy: (b[0] * iz[0] + b[1] * iz[1] + b[2] * iz[2]) * inv_area,
            g0: (c[0] * iz[0] + c[1] * iz[1] + c[2] * iz[2]) * inv_area,
        }
    }
}

/// The per-frame buffers of one render target.
pub struct Buffers<'a> {
    pub color: &'a mut [u8],
    pub depth: &'a mut [f32],
    pub ids: &'a mut [u32],
}

impl View {
    /// World point to camera frame (x right, y down, z forward).
    pub fn to_camera(&self, p: Vec3) -> Vec3 {
        self.cam.world_to_camera(p)
    }

    fn project(&self, pc: Vec3) -> (f32, f32, f32) {
        let iz = 1.0 / pc.z;
        (
            self.cx + self.fx * pc.x * iz,
            self.cy + self.fy * pc.y * iz,
            iz,
        )
    }

    /// Transforms, culls, clips and projects `tris`, appending the visible ones to `out`.
    /// Triangles with any of the `skip` flags are left out; `shade` gives each triangle's final
    /// colour (or `None` to leave it out).
    pub fn project_tris(
        &self,
        tris: &[Tri],
        skip: u8,
        shade: &dyn Fn(&Tri) -> Option<[u8; 3]>,
        out: &mut Vec<ScreenTri>,
    ) {
        // Screen coordinates go through u16 casts (see `ceil_pos`).
        assert!(self.width < 65535 && self.height < 65535, "frame too large");
        for t in tris {
            if t.flags & skip != 0 {
                continue;
            }
            let to_eye = t.p[0] - self.cam.origin;
            if t.flags & NO_CULL == 0 && t.normal.dot(to_eye) >= 0.0 {
                continue; // back face
            }
            let pc = [
                self.to_camera(t.p[0]),
                self.to_camera(t.p[1]),
                self.to_camera(t.p[2]),
            ];
            if pc.iter().all(|p| p.z < self.near) || pc.iter().all(|p| p.z > self.far) {
                continue;
            }
            // Shade only what survives the screen tests (most culled triangles fail those).
            if pc.iter().all(|p| p.z >= self.near) {
                if let Some(st) = self.setup(pc) {
                    if let Some(color) = shade(t) {
                        out.push(st.finish(color, t.id, self.width as f32));
                    }
                }
                continue;
            }
            // Clip the triangle against the near plane (one plane: at most a quad remains).
            let mut poly: [Vec3; 4] = [Vec3::ZERO; 4];
            let mut n = 0;
            for i in 0..3 {
                let (a, b) = (pc[i], pc[(i + 1) % 3]);
                if a.z >= self.near {
                    poly[n] = a;
                    n += 1;
                }
                if (a.z >= self.near) != (b.z >= self.near) {
                    let s = (self.near - a.z) / (b.z - a.z);
                    poly[n] = a + (b - a) * s;
                    n += 1;
                }
            }
            let mut color = None;
            for k in 1..n.saturating_sub(1) {
                let Some(st) = self.setup([poly[0], poly[k], poly[k + 1]]) else {
                    continue;
                };
                if color.is_none() {
                    color = Some(shade(t));
                }
                let Some(Some(c)) = color else { break };
                out.push(st.finish(c, t.id, self.width as f32));
            }
        }
    }

    /// Projects a camera-frame triangle in front of the near plane; `None` when it covers no
    /// pixel centre of the target.
    #[inline(always)] // keeps the corners in registers (a call passes them through memory)
    fn setup(&self, pc: [Vec3; 3]) -> Option<Projected> {
        let a = self.project(pc[0]);
        let b = self.project(pc[1]);
        let c = self.project(pc[2]);
        let (w, h) = (self.width as f32, self.height as f32);
        let xmin = min_of(min_of(a.0, b.0), c.0);
        let xmax = max_of(max_of(a.0, b.0), c.0);
        let ymin = min_of(min_of(a.1, b.1), c.1);
        let ymax = max_of(max_of(a.1, b.1), c.1);
        if xmax < 0.0 || ymax < 0.0 || xmin >= w || ymin >= h {
            return None;
        }
        // Rows and columns whose pixel centres (k + 0.5) the bounding box spans; a triangle
        // between centres covers no pixel at all.
        let (ry0, ry1) = (ceil_pos(ymin - 0.5), min_of(ymax - 0.5, h - 1.0));
        let (cx0, cx1) = (ceil_pos(xmin - 0.5), min_of(xmax - 0.5, w - 1.0));
        if ry1 < 0.0 || cx1 < 0.0 || ry0 as f32 > ry1 || cx0 as f32 > cx1 {
            return None;
        }
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-9 {
            return None;
        }
        // Normalise the winding so that inside means all edge functions >= 0.
        let (b, c) = if area > 0.0 { (b, c) } else { (c, b) };
        Some(Projected {
            x: [a.0, b.0, c.0],
            y: [a.1, b.1, c.1],
            iz: [a.2, b.2, c.2],
            ymin: ry0,
            ymax: usize::from(ry1 as u16).min(self.height - 1), // 0 <= ry1 < height
        })
    }
}

/// A projected triangle before it is shaded.
struct Projected {
    x: [f32; 3],
    y: [f32; 3],
    iz: [f32; 3],
    ymin: usize,
    ymax: usize,
}

impl Projected {
    /// The triangle ready to fill a target `wf` pixels wide.
    fn finish(self, color: [u8; 3], id: u32, wf: f32) -> ScreenTri {
        ScreenTri {
            edges: Edges::new(self.x, self.y, self.iz, wf),
            color,
            id,
            ymin: self.ymin,
            ymax: self.ymax,
        }
    }
}

/// Fills rows `y0 .. y0 + rows` of the target from `tris` (buffers hold exactly those rows).
///
/// The depth buffer holds reciprocal depth (larger is nearer) so that no fragment divides.
fn fill_band(tris: &[ScreenTri], width: usize, y0: usize, rows: usize, buf: Buffers<'_>) {
    let y1 = y0 + rows;
    let wf = width as f32;
    for t in tris {
        if t.ymax < y0 || t.ymin >= y1 {
            continue;
        }
        let Edges {
            left,
            right,
            flat,
            gx,
            gy,
            g0,
        } = t.edges;
        let ys = t.ymin.max(y0);
        let ye = t.ymax.min(y1 - 1);
        let bound = |(b, c, inv): (f32, f32, f32), py: f32| (b * py + c) * inv;
        for y in ys..=ye {
            let py = y as f32 + 0.5;
            if flat.is_some_and(|(b, c)| b * py + c < 0.0) {
                continue;
            }
            // The exact span of pixel centres inside all three edges on this row.
            let lo = max_of(max_of(bound(left[0], py), bound(left[1], py)), 0.0);
            let hi = min_of(min_of(bound(right[0], py), bound(right[1], py)), wf);
            if lo > hi {
                continue;
            }
            // Pixel centres x + 0.5 in [lo, hi]; lo >= 0 here, so casts truncate toward floor.
            let xs = ceil_pos(lo - 0.5);
            let hi = min_of(hi - 0.5, wf - 1.0);
            if hi < 0.0 || xs as f32 > hi {
                continue;
            }
            let xe = usize::from(hi as u16); // 0 <= hi < width
            let (k0, k1) = ((y - y0) * width + xs, (y - y0) * width + xe + 1);
            let mut iz = gx * (xs as f32 + 0.5) + gy * py + g0;
            let span = buf.depth[k0..k1]
                .iter_mut()
                .zip(&mut buf.ids[k0..k1])
                .zip(buf.color[3 * k0..3 * k1].chunks_exact_mut(3));
            for ((d, id), px) in span {
                if iz > *d {
                    *d = iz;
                    *id = t.id;
                    px.copy_from_slice(&t.color);
                }
                iz += gx;
            }
        }
    }
}

/// `ceil` of a screen coordinate (below 65535; negative ones give 0) without a libm call
/// (which x86-64 without SSE4.1 would make): the cast to `u16` saturates, so it is the clamp
/// at 0 as well, in fewer instructions than a cast to a wider integer.
fn ceil_pos(v: f32) -> usize {
    let i = v as u16;
    usize::from(i) + usize::from(f32::from(i) < v)
}

/// `f32::max` for values that are never NaN (screen coordinates, finite by construction):
/// a single instruction, without the NaN handling `f32::max` adds. Which of two equal values
/// (+0 and -0) it returns makes no difference to any caller.
fn max_of(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// `f32::min` for values that are never NaN, as [`max_of`].
fn min_of(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// Fills the whole target, splitting its rows into `bands` filled in parallel.
///
/// `buf.depth` must come in filled with zeros (reciprocal depth of "nothing") and leaves
/// holding reciprocal depth: [`to_metres`] converts it (the finish pass does, as it goes).
pub fn fill(tris: &[ScreenTri], width: usize, height: usize, bands: usize, buf: Buffers<'_>) {
    // Screen coordinates go through u16 casts (see `ceil_pos`).
    assert!(width < 65535 && height < 65535, "frame too large");
    let rows = height.div_ceil(bands.max(1)).max(1);
    if bands <= 1 {
        fill_band(
            tris,
            width,
            0,
            height,
            Buffers {
                color: buf.color,
                depth: buf.depth,
                ids: buf.ids,
            },
        );
    } else {
        fill_bands(
            tris,
            width,
            rows,
            Buffers {
                color: buf.color,
                depth: buf.depth,
                ids: buf.ids,
            },
        );
    }
}

/// Depth in metres from the rasterizer's reciprocal depth (infinity where nothing was drawn).
pub fn to_metres(iz: f32) -> f32 {
    if iz > 0.0 {
        1.0 / iz
    } else {
        f32::INFINITY
    }
}

fn fill_bands(tris: &[ScreenTri], width: usize, rows: usize, buf: Buffers<'_>) {
    buf.color
        .par_chunks_mut(rows * width * 3)
        .zip(buf.depth.par_chunks_mut(rows * width))
        .zip(buf.ids.par_chunks_mut(rows * width))
        .enumerate()
        .for_each(|(i, ((color, depth), ids))| {
            let n = depth.len() / width;
            fill_band(tris, width, i * rows, n, Buffers { color, depth, ids });
        });
}
