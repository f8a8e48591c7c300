//! The camera: a CPU software renderer of what the UAV's forward camera sees.
//!
//! The town's static triangles are built once per town and culled by chunk; the actors'
//! figures are built per frame. Triangles are flat-shaded by the sun (directional + ambient),
//! rasterized with a z-buffer in parallel bands, then sky, fog, rain and night are applied per
//! pixel. The same world state and weather give the same image, bit for bit.

mod figures;
pub mod light;
pub mod mesh;
mod network_mesh;
pub mod raster;

use crate::actors::Actor;
use crate::episode::Weather;
use crate::geometry::{CameraModel, CameraPose, Pose4, Rotation3, Vec3};
use crate::town::{RoadSource, Town};
use figures::actor_mesh;
use light::Lighting;
use mesh::{Mesh, StaticMesh, Tri, ALWAYS_LIT, DETAIL, GROUND, LIT_AT_NIGHT, NIGHT_ONLY};
use raster::{fill, Buffers, ScreenTri, View};
use std::sync::{Arc, Mutex, OnceLock};

/// What to render and how.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// The 800x600 native frame instead of the 224x224 letterboxed policy frame.
    pub native: bool,
    /// 2x2 supersampling.
    pub antialias: bool,
    /// Row bands filled in parallel (1 = single-threaded).
    pub bands: usize,
    /// Farthest distance drawn (metres).
    pub far: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            native: false,
            antialias: false,
            bands: 1,
            far: 220.0,
        }
    }
}

/// A rendered frame: RGB uint8 HWC, plus depth (metres along the optical axis, infinity for sky)
/// and instance ids (0 = scene, actor index + 1), all at the frame's full size.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    pub depth: Vec<f32>,
    pub ids: Vec<u32>,
}

impl Frame {
    /// A `width` x `height` frame of zeros (depth zero: the rasterizer's "nothing yet").
    pub fn blank(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            rgb: vec![0; n * 3],
            depth: vec![0.0; n],
            ids: vec![0; n],
        }
    }

    /// Number of pixels showing actor `index`.
    pub fn pixels_of(&self, index: usize) -> usize {
        let id = index as u32 + 1;
        self.ids.iter().filter(|&&i| i == id).count()
    }
}

/// The static mesh of a town, built once per process (per town and road source).
pub fn static_mesh(town: &Town) -> Arc<StaticMesh> {
    type Cache = Mutex<Vec<((String, RoadSource), Arc<StaticMesh>)>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(Vec::new()));
    let source = town.source();
    // called for every frame: look the town up without allocating its key
    let find = |entries: &[((String, RoadSource), Arc<StaticMesh>)]| {
        entries
            .iter()
            .find(|((name, s), _)| *name == town.name && *s == source)
            .map(|(_, m)| m.clone())
    };
    if let Some(m) = find(&cache.lock().unwrap_or_else(|e| e.into_inner())) {
        return m;
    }
    let mesh = Arc::new(StaticMesh::build(town));
    let mut guard = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(m) = find(&guard) {
        return m;
    }
    guard.push(((town.name.clone(), source), mesh.clone()));
    mesh
}

/// Frustum planes (inward normals) of a view, for culling chunks and actors.
struct Frustum {
    planes: [(Vec3, f32); 5],
}

impl Frustum {
    fn new(view: &View) -> Self {
        let cam = &view.cam;
        let dir = |x: f32, y: f32| {
            cam.rot.apply_inverse(Vec3::new(
                (x - view.cx) / view.fx,
                (y - view.cy) / view.fy,
                1.0,
            ))
        };
        let o = cam.origin;
        let (w, h) = (view.width as f32, view.height as f32);
        let corners = [dir(0.0, 0.0), dir(w, 0.0), dir(w, h), dir(0.0, h)];
        let forward = cam.rot.apply_inverse(Vec3::new(0.0, 0.0, 1.0));
        let mut planes = [(forward, forward.dot(o) + view.near); 5];
        for i in 0..4 {
            let n = corners[i].cross(corners[(i + 1) % 4]).normalize();
            planes[i + 1] = (n, n.dot(o));
        }
        Self { planes }
    }

    fn sphere_visible(&self, c: Vec3, r: f32) -> bool {
        self.planes.iter().all(|(n, d)| n.dot(c) - d >= -r)
    }

    fn box_visible(&self, min: Vec3, max: Vec3) -> bool {
        self.planes.iter().all(|(n, d)| {
            let p = Vec3::new(
                if n.x >= 0.0 { max.x } else { min.x },
                if n.y >= 0.0 { max.y } else { min.y },
                if n.z >= 0.0 { max.z } else { min.z },
            );
            n.dot(p) - d >= 0.0
        })
    }
}

/// Everything a frame is drawn from.
pub struct Scene<'a> {
    pub mesh: &'a StaticMesh,
    /// The town's extent (x0, y0, x1, y1): ground inside is paved lots, outside fields.
    pub bounds: [f32; 4],
    pub actors: &'a [Actor],
    pub weather: &'a Weather,
    /// Extra triangles drawn as they are (markers in the top-down map).
    pub overlay: Option<&'a Mesh>,
    /// Varies the rain streaks from frame to frame (deterministically).
    pub frame_seed: u64,
}

/// Renders the forward camera of a UAV at `uav`.
pub fn render_camera(
    scene: &Scene<'_>,
    camera: &CameraModel,
    uav: &Pose4,
    opts: &RenderOptions,
) -> Frame {
    let mut frame = Frame::default();
    render_camera_into(scene, camera, uav, opts, &mut frame);
    frame
}

/// Like [`render_camera`], reusing `frame`'s buffers (no allocation once they are big enough).
pub fn render_camera_into(
    scene: &Scene<'_>,
    camera: &CameraModel,
    uav: &Pose4,
    opts: &RenderOptions,
    frame: &mut Frame,
) {
    let ss = if opts.antialias { 2 } else { 1 };
    let (fw, fh, content_w, content_h, offset_y) = layout(camera, opts);
    let view = camera_view(camera, uav, opts);
    // Zero padding above and below the content (the letterbox); depth there is "nothing".
    // A frame of the same size is reused as it is: its padding is untouched by drawing, and
    // every content pixel is written again below.
    if (frame.width, frame.height, frame.rgb.len()) != (fw, fh, fw * fh * 3) {
        frame.width = fw;
        frame.height = fh;
        reset(&mut frame.rgb, fw * fh * 3, 0);
        reset(&mut frame.depth, fw * fh, f32::INFINITY);
        reset(&mut frame.ids, fw * fh, 0);
    }
    let (start, n) = (offset_y * fw, content_w * content_h);
    let (rgb, depth, ids) = (
        &mut frame.rgb[start * 3..(start + n) * 3],
        &mut frame.depth[start..start + n],
        &mut frame.ids[start..start + n],
    );
    if ss > 1 {
        let content = downsample(&draw(scene, &view, opts.bands), ss);
        rgb.copy_from_slice(&content.rgb);
        depth.copy_from_slice(&content.depth);
        ids.copy_from_slice(&content.ids);
    } else {
        // The content rows are contiguous in the padded frame: draw straight into them.
        depth.fill(0.0);
        ids.fill(0);
        draw_into(
            scene,
            &view,
            opts.bands,
            Buffers {
                color: rgb,
                depth,
                ids,
            },
        );
    }
}

fn reset<T: Copy>(v: &mut Vec<T>, len: usize, value: T) {
    v.clear();
    v.resize(len, value);
}

/// (frame width, frame height, content width, content height, content row offset): the
/// native frame, or the policy frame scaled by its larger side and padded in height.
fn layout(camera: &CameraModel, opts: &RenderOptions) -> (usize, usize, usize, usize, usize) {
    if opts.native {
        let (w, h) = (camera.width as usize, camera.height as usize);
        (w, h, w, h, 0)
    } else {
        let (cw, ch) = camera.letterbox_content();
        let (_, oy) = camera.letterbox_offset();
        let s = camera.policy_size as usize;
        (s, s, cw as usize, ch as usize, oy as usize)
    }
}

/// The pinhole view of the content area (supersampled when antialiasing).
fn camera_view(camera: &CameraModel, uav: &Pose4, opts: &RenderOptions) -> View {
    let ss = if opts.antialias { 2 } else { 1 };
    let (_, _, cw, ch, _) = layout(camera, opts);
    let f = camera.focal() * (cw as f32 / camera.width as f32) * ss as f32;
    View {
        cam: camera.pose(uav),
        fx: f,
        fy: f,
        cx: (cw * ss) as f32 * 0.5,
        cy: (ch * ss) as f32 * 0.5,
        width: cw * ss,
        height: ch * ss,
        near: 0.05,
        far: opts.far,
    }
}

/// Pixels actor `index` covers in the camera frame when drawn alone (no occluders).
pub fn solo_coverage(
    actor: &Actor,
    index: usize,
    camera: &CameraModel,
    uav: &Pose4,
    opts: &RenderOptions,
    scratch: &mut Frame,
) -> usize {
    let view = camera_view(camera, uav, opts);
    let mut m = Mesh::default();
    actor_mesh(actor, index as u32 + 1, &mut m, figure_detail(&view, actor));
    let mut screen = Vec::with_capacity(m.tris.len());
    view.project_tris(&m.tris, NIGHT_ONLY, &|_| Some([255, 255, 255]), &mut screen);
    let (w, h) = (view.width, view.height);
    // A reused frame, reset to blank: a fresh one each step costs page faults, not just zeros.
    let f = scratch;
    (f.width, f.height) = (w, h);
    reset(&mut f.rgb, w * h * 3, 0);
    reset(&mut f.depth, w * h, 0.0);
    reset(&mut f.ids, w * h, 0);
    fill(
        &screen,
        w,
        h,
        1,
        Buffers {
            color: &mut f.rgb,
            depth: &mut f.depth,
            ids: &mut f.ids,
        },
    );
    let covered = f.ids.iter().filter(|&&i| i != 0).count();
    let ss = if opts.antialias { 4 } else { 1 };
    covered.div_ceil(ss)
}

/// Map markers: a ring round the target and an arrow at the UAV, pointing where it looks.
pub fn topdown_markers(uav: &Pose4, target: &Pose4, scale: f32) -> Mesh {
    let mut m = Mesh::default();
    let z = 60.0;
    let ring = [1.0, 0.1, 0.9];
    let (r0, r1) = (2.5 * scale, 3.4 * scale);
    for k in 0..16 {
        let (a0, a1) = (
            k as f32 * std::f32::consts::TAU / 16.0,
            (k + 1) as f32 * std::f32::consts::TAU / 16.0,
        );
        let p = |r: f32, a: f32| Vec3::new(target.x + r * a.cos(), target.y + r * a.sin(), z);
        m.quad(
            [p(r0, a0), p(r1, a0), p(r1, a1), p(r0, a1)],
            ring,
            0,
            ALWAYS_LIT | mesh::NO_CULL,
        );
    }
    let f = |dx: f32, dy: f32| {
        uav.body_to_world(Vec3::new(dx * scale, dy * scale, 0.0)) + Vec3::new(0.0, 0.0, z - uav.z)
    };
    m.quad(
        [f(3.0, 0.0), f(-2.0, 1.8), f(-1.0, 0.0), f(-2.0, -1.8)],
        [1.0, 0.15, 0.1],
        0,
        ALWAYS_LIT | mesh::NO_CULL,
    );
    m
}

/// A top-down map of the whole town (north up), with an overlay.
pub fn render_topdown(scene: &Scene<'_>, size: usize) -> Frame {
    let b = scene.bounds;
    let (cx, cy) = ((b[0] + b[2]) * 0.5, (b[1] + b[3]) * 0.5);
    let half = (b[2] - b[0]).max(b[3] - b[1]) * 0.5;
    // A camera high above looking straight down is all but orthographic.
    let altitude = 4000.0;
    let rot = Rotation3::world_to_camera(
        0.0,
        std::f32::consts::FRAC_PI_2,
        -std::f32::consts::FRAC_PI_2,
    );
    let cam = CameraPose {
        origin: Vec3::new(cx, cy, altitude),
        rot,
    };
    let f = size as f32 * 0.5 * altitude / half;
    let view = View {
        cam,
        fx: f,
        fy: f,
        cx: size as f32 * 0.5,
        cy: size as f32 * 0.5,
        width: size,
        height: size,
        near: 1.0,
        far: altitude + 10.0,
    };
    draw(scene, &view, 2)
}

fn draw(scene: &Scene<'_>, view: &View, bands: usize) -> Frame {
    let mut frame = Frame::blank(view.width, view.height);
    draw_into(
        scene,
        view,
        bands,
        Buffers {
            color: &mut frame.rgb,
            depth: &mut frame.depth,
            ids: &mut frame.ids,
        },
    );
    frame
}

/// Draws into buffers of the view's size; `buf.depth` must come in as zeros.
fn draw_into(scene: &Scene<'_>, view: &View, bands: usize, buf: Buffers<'_>) {
    let light = Lighting::new(scene.weather);
    let frustum = Frustum::new(view);
    let night = light.is_night();
    let shade = |t: &Tri| -> Option<[u8; 3]> {
        let mut lum = light.lambert(t.normal);
        if t.flags & LIT_AT_NIGHT != 0 && night {
            lum = lum.max(0.95);
        }
        if t.flags & ALWAYS_LIT != 0 {
            lum = lum.max(0.85);
        }
        let mut c = [
            t.color[0] * lum * light.sun_color[0],
            t.color[1] * lum * light.sun_color[1],
            t.color[2] * lum * light.sun_color[2],
        ];
        if t.flags & GROUND != 0 {
            let k = light.wet_darkening;
            c = [c[0] * k, c[1] * k, c[2] * k];
        }
        let c = light.rainy(c);
        Some(light::u8c(c))
    };
    // Per-thread scratch lists: a frame's triangles are rebuilt every frame, their memory is not.
    thread_local! {
        static SCRATCH: std::cell::RefCell<(Vec<ScreenTri>, Mesh)> = std::cell::RefCell::new((Vec::new(), Mesh::default()));
    }
    SCRATCH.with(|cell| {
        // A frame drawn while this thread waits inside another frame's parallel fill (rayon
        // work stealing) finds the scratch taken and uses lists of its own.
        let mut own = (Vec::new(), Mesh::default());
        let mut guard = cell.try_borrow_mut();
        let (screen, actor_tris) = match guard.as_deref_mut() {
            Ok(lists) => lists,
            Err(_) => &mut own,
        };
        screen.clear();
        actor_tris.tris.clear();
        draw_lists(scene, view, &frustum, night, &shade, screen, actor_tris);
        let Buffers { color, depth, ids } = buf;
        fill(
            screen,
            view.width,
            view.height,
            bands,
            Buffers {
                color: &mut *color,
                depth: &mut *depth,
                ids,
            },
        );
        light.finish(view, color, depth, scene.frame_seed, scene.bounds, bands);
    });
}

/// Whether an actor stands tall enough in this view (about 24 pixels) to draw its details.
fn figure_detail(view: &View, a: &Actor) -> bool {
    let d = (a.pose.position() - view.cam.origin).length().max(0.1);
    view.fx * a.half.z * 2.0 / d >= 24.0
}

/// Projects the visible static chunks and actors into `screen`.
#[allow(clippy::too_many_arguments)]
fn draw_lists(
    scene: &Scene<'_>,
    view: &View,
    frustum: &Frustum,
    night: bool,
    shade: &dyn Fn(&Tri) -> Option<[u8; 3]>,
    screen: &mut Vec<ScreenTri>,
    actor_tris: &mut Mesh,
) {
    let mesh = scene.mesh;
    let skip_always = if night { 0 } else { NIGHT_ONLY };
    for chunk in &mesh.chunks {
        let centre = (chunk.min + chunk.max) * 0.5;
        let radius = (chunk.max - chunk.min).length() * 0.5;
        if (centre - view.cam.origin).length() - radius > view.far
            || !frustum.box_visible(chunk.min, chunk.max)
        {
            continue;
        }
        // Window bands and lane dashes shrink below four pixels beyond this distance.
        let detail_range = view.fx * 3.2 / 4.0;
        let dist = (centre - view.cam.origin).length() - radius;
        let skip = skip_always | if dist > detail_range { DETAIL } else { 0 };
        view.project_tris(&chunk.mesh.tris, skip, shade, screen);
    }
    for (i, a) in scene.actors.iter().enumerate() {
        let r = a.half.length();
        if (a.pose.position() - view.cam.origin).length() - r > view.far
            || !frustum.sphere_visible(a.pose.position(), r)
        {
            continue;
        }
        actor_mesh(a, i as u32 + 1, actor_tris, figure_detail(view, a));
    }
    if let Some(o) = scene.overlay {
        actor_tris.extend(o);
    }
    view.project_tris(&actor_tris.tris, skip_always, shade, screen);
}

/// Box-filters a supersampled frame down by `ss` (depth: nearest of the block; ids: the
/// top-left sample).
fn downsample(f: &Frame, ss: usize) -> Frame {
    let (w, h) = (f.width / ss, f.height / ss);
    let mut out = Frame::blank(w, h);
    let n = (ss * ss) as u32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0u32; 3];
            let mut d = f32::INFINITY;
            for sy in 0..ss {
                for sx in 0..ss {
                    let k = (y * ss + sy) * f.width + x * ss + sx;
                    for (a, v) in acc.iter_mut().zip(&f.rgb[3 * k..3 * k + 3]) {
                        *a += u32::from(*v);
                    }
                    d = d.min(f.depth[k]);
                }
            }
            let o = y * w + x;
            for (v, a) in out.rgb[3 * o..3 * o + 3].iter_mut().zip(acc) {
                *v = ((a + n / 2) / n) as u8;
            }
            out.depth[o] = d;
            out.ids[o] = f.ids[(y * ss) * f.width + x * ss];
        }
    }
    out
}

#[cfg(test)]
mod tests;
