//! Light and weather: sun direction and colour, ambient by sun altitude (night below 0 deg),
//! sky with the sun disc, the analytic ground plane, fog by density and distance, rain and
//! wetness. Everything is a pure function of the weather and the frame seed.

use super::raster::{to_metres, View};
use crate::episode::Weather;
use crate::geometry::Vec3;
use std::cell::RefCell;
use std::sync::Arc;

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

pub struct Lighting {
    /// Unit vector toward the sun.
    pub sun: Vec3,
    /// 0 at night, 1 in full day.
    pub day: f32,
    pub ambient: f32,
    pub diffuse: f32,
    pub sun_color: [f32; 3],
    pub sky_zenith: [f32; 3],
    pub sky_horizon: [f32; 3],
    pub fog_color: [f32; 3],
    /// Fog extinction per metre beyond `fog_start`.
    pub fog_k: f32,
    pub fog_start: f32,
    /// Rain strength in [0, 1].
    pub rain: f32,
    /// Multiplier on ground colours for wet roads and puddles.
    pub wet_darkening: f32,
    /// The weather's bits: everything here derives from them (the key of cached tables).
    key: [u32; 9],
}

impl Lighting {
    pub fn new(w: &Weather) -> Self {
        let alt = w.sun_altitude_angle.to_radians();
        let az = w.sun_azimuth_angle.to_radians();
        let sun = Vec3::new(alt.cos() * az.cos(), alt.cos() * az.sin(), alt.sin());
        let day = smoothstep(-3.0, 12.0, w.sun_altitude_angle);
        let cloud = w.cloudiness / 100.0;
        let rain = w.precipitation / 100.0;
        // Low sun is warm; clouds and rain flatten the light.
        let warm = 1.0 - smoothstep(3.0, 25.0, w.sun_altitude_angle);
        let sun_color = mix([1.0, 0.98, 0.95], [1.0, 0.72, 0.48], warm * day);
        let ambient = (0.07 + 0.38 * day) * (1.0 - 0.1 * cloud);
        let diffuse = 0.62 * day * (1.0 - 0.55 * cloud - 0.4 * rain).max(0.1);
        let day_zenith = mix([0.28, 0.5, 0.86], [0.55, 0.58, 0.62], cloud + rain);
        let day_horizon = mix([0.72, 0.8, 0.9], [0.68, 0.69, 0.7], cloud + rain);
        let night_sky = [0.012, 0.016, 0.04];
        let mut sky_horizon = mix(night_sky, day_horizon, day);
        let dusk = warm * smoothstep(-4.0, 2.0, w.sun_altitude_angle) * (1.0 - 0.6 * cloud);
        sky_horizon = mix(sky_horizon, [0.95, 0.55, 0.3], 0.55 * dusk);
        let sky_zenith = mix(night_sky, day_zenith, day);
        let fog_color = mix(
            [0.04, 0.045, 0.06],
            mix(sky_horizon, [0.75, 0.76, 0.78], 0.5),
            day.max(0.05),
        );
        Self {
            sun,
            day,
            ambient,
            diffuse,
            sun_color,
            sky_zenith,
            sky_horizon,
            fog_color,
            fog_k: w.fog_density / 100.0 * 0.04,
            fog_start: w.fog_distance * 0.25,
            rain,
            wet_darkening: 1.0 - 0.035 * w.wetness - 0.012 * w.precipitation_deposits,
            key: w.values().map(f32::to_bits),
        }
    }

    pub fn is_night(&self) -> bool {
        self.day < 0.35
    }

    /// Brightness of a face with `normal`: ambient plus the sun's Lambert term.
    pub fn lambert(&self, normal: Vec3) -> f32 {
        // Faces turned away still get some sky light from above.
        let sky = 0.5 + 0.5 * normal.z;
        self.ambient * (0.7 + 0.3 * sky) + self.diffuse * normal.dot(self.sun).max(0.0)
    }

    /// Fog amount in [0, 0.95] at distance `d` along the ray.
    fn fog(&self, d: f32) -> f32 {
        // Air is clear for the first 40 m, then a light haze builds up.
        let haze = 1.0 - (-(d - 40.0).max(0.0) / 900.0).exp();
        let fog = if d > self.fog_start {
            1.0 - (-(d - self.fog_start) * self.fog_k).exp()
        } else {
            0.0
        };
        (haze * 0.35 + fog).min(0.95)
    }

    /// The sky's colour at elevation sine `z` (0 at the horizon, 1 at the zenith).
    fn gradient(&self, z: f32) -> [f32; 3] {
        mix(self.sky_horizon, self.sky_zenith, z.max(0.0).sqrt())
    }

    fn sky(&self, dir: Vec3) -> [f32; 3] {
        let mut c = self.gradient(dir.z);
        let s = dir.dot(self.sun);
        if self.sun.z > -0.05 {
            // The sun disc and its glow.
            let glow = ((s - 0.96) / 0.04).clamp(0.0, 1.0).powi(3) * 0.4 * (1.0 - self.rain);
            let disc = if s > 0.9995 { 1.0 } else { 0.0 };
            let t = (glow + disc).min(1.0);
            c = mix(c, [1.0, 0.95, 0.85], t);
        }
        c
    }

    /// Sky and ground where nothing was drawn; fog and rain everywhere. `depth` comes in as
    /// the rasterizer left it (reciprocal depth) and leaves in metres. Rows are processed in
    /// `bands` parallel groups.
    pub fn finish(
        &self,
        view: &View,
        rgb: &mut [u8],
        depth: &mut [f32],
        frame_seed: u64,
        bounds: [f32; 4],
        bands: usize,
    ) {
        let w = view.width;
        // Ray length per unit optical depth: sqrt(1 + u^2 + v^2), u per column, v per row.
        let u2: Vec<f32> = (0..w)
            .map(|x| ((x as f32 + 0.5 - view.cx) / view.fx).powi(2))
            .collect();
        // The glow reaches rays within acos(0.96) (16.3 degrees) of the sun, and the view's
        // rays lie within the angle of its corners from the optical axis. With the sun farther
        // from the axis than both (and a degree to spare for rounding), no pixel shows it.
        let corner = ((view.cx / view.fx).powi(2) + (view.cy / view.fy).powi(2))
            .sqrt()
            .atan();
        let reach = corner + 0.96f32.acos() + 1f32.to_radians();
        let forward = view.cam.rot.apply_inverse(Vec3::new(0.0, 0.0, 1.0));
        let ctx = FinishCtx {
            light: self,
            view,
            tables: &self.tables(),
            u2,
            bounds,
            sun_in_view: reach >= std::f32::consts::PI || forward.dot(self.sun) >= reach.cos(),
        };
        let rows_per = view.height.div_ceil(bands.max(1)).max(1);
        if bands <= 1 {
            ctx.rows(0, rgb, depth, w);
        } else {
            use rayon::prelude::*;
            rgb.par_chunks_mut(rows_per * w * 3)
                .zip(depth.par_chunks_mut(rows_per * w))
                .enumerate()
                .for_each(|(i, (rgb, depth))| ctx.rows(i * rows_per, rgb, depth, w));
        }
        self.rain_streaks(rgb, view.width, view.height, frame_seed);
    }

    /// A colour seen through rain: contrast lowered toward its grey.
    pub fn rainy(&self, c: [f32; 3]) -> [f32; 3] {
        let g = (c[0] + c[1] + c[2]) / 3.0;
        mix(c, [g; 3], 0.35 * self.rain)
    }

    /// Thin falling streaks, about 0.4% of the pixels at full rain, deterministic in the seed.
    fn rain_streaks(&self, rgb: &mut [u8], w: usize, h: usize, frame_seed: u64) {
        let n = (self.rain * 0.004 * (w * h) as f32 / 8.0) as u32;
        let len = (h / 21).max(4);
        let seed = frame_seed as u32 ^ (frame_seed >> 32) as u32;
        for i in 0..n {
            let x = hash32(i, 1, seed) as usize % w;
            let y0 = hash32(i, 2, seed) as usize % h;
            for y in y0..(y0 + len).min(h) {
                let k = 3 * (y * w + x);
                let c = blend([rgb[k], rgb[k + 1], rgb[k + 2]], [204, 209, 217], 90);
                rgb[k..k + 3].copy_from_slice(&c);
            }
        }
    }
}

/// The finish pass's tables, which depend on the weather alone: fog by distance (per metre, as
/// an 8-bit blend weight), the sky gradient by elevation, the ground's and the fog's colours.
struct Tables {
    fog: Box<[u16; FOG_LUT]>,
    sky: Box<[[u8; 3]; SKY_LUT]>,
    lot: [u8; 3],
    grass: [u8; 3],
    fog_color: [u8; 3],
    /// Distances below this (metres) index only zeros of `fog`: clear air.
    clear: f32,
}

impl Lighting {
    fn build_tables(&self) -> Tables {
        let mut fog = Box::new([0u16; FOG_LUT]);
        for (d, f) in fog.iter_mut().enumerate() {
            *f = (self.fog(d as f32) * 256.0) as u16;
        }
        // The sun is added per pixel, only near its direction.
        let mut sky = Box::new([[0u8; 3]; SKY_LUT]);
        for (i, c) in sky.iter_mut().enumerate() {
            *c = u8c(self.rainy(self.gradient(i as f32 / (SKY_LUT - 1) as f32)));
        }
        let g = self.lambert(Vec3::new(0.0, 0.0, 1.0)) * self.wet_darkening;
        Tables {
            sky,
            lot: u8c(self.rainy([0.4 * g, 0.43 * g, 0.34 * g])),
            grass: u8c(self.rainy([0.3 * g, 0.38 * g, 0.2 * g])),
            fog_color: u8c(self.fog_color),
            clear: fog.iter().take_while(|&&f| f == 0).count() as f32,
            fog,
        }
    }

    /// This weather's tables: each thread keeps the last [`TABLES_KEPT`] it built (an episode
    /// keeps its weather, so its frames after the first find them).
    fn tables(&self) -> Arc<Tables> {
        thread_local! {
            static CACHE: RefCell<Vec<([u32; 9], Arc<Tables>)>> = const { RefCell::new(Vec::new()) };
        }
        CACHE.with(|cell| {
            let mut cache = cell.borrow_mut();
            if let Some(k) = cache.iter().position(|(key, _)| *key == self.key) {
                // Most recent last.
                let hit = cache.remove(k);
                let tables = hit.1.clone();
                cache.push(hit);
                return tables;
            }
            let tables = Arc::new(self.build_tables());
            if cache.len() == TABLES_KEPT {
                cache.remove(0);
            }
            cache.push((self.key, tables.clone()));
            tables
        })
    }
}

struct FinishCtx<'a> {
    light: &'a Lighting,
    view: &'a View,
    tables: &'a Tables,
    u2: Vec<f32>,
    bounds: [f32; 4],
    /// Whether the sun's disc or glow may show in this view (else no pixel needs the test).
    sun_in_view: bool,
}

fn blend(c: [u8; 3], to: [u8; 3], wgt: u16) -> [u8; 3] {
    let (a, b) = (256 - u32::from(wgt), u32::from(wgt));
    [
        ((u32::from(c[0]) * a + u32::from(to[0]) * b) >> 8) as u8,
        ((u32::from(c[1]) * a + u32::from(to[1]) * b) >> 8) as u8,
        ((u32::from(c[2]) * a + u32::from(to[2]) * b) >> 8) as u8,
    ]
}

/// A colour in [0, 1] to bytes, rounded. The cast to `u8` saturates, which is the clamp to
/// [0, 1] (NaN to 0) as well: the same bytes as clamping first, in fewer instructions.
pub(super) fn u8c(c: [f32; 3]) -> [u8; 3] {
    c.map(|v| (v * 255.0 + 0.5) as u8)
}

impl FinishCtx<'_> {
    /// Rows `y0..` of the frame (`rgb` and `depth` hold exactly those rows).
    fn rows(&self, y0: usize, rgb: &mut [u8], depth: &mut [f32], w: usize) {
        let l = self.light;
        let view = self.view;
        let rot = &view.cam.rot;
        let o = view.cam.origin;
        let d0 = rot.apply_inverse(Vec3::new(-view.cx / view.fx, -view.cy / view.fy, 1.0));
        let dx = rot.apply_inverse(Vec3::new(1.0 / view.fx, 0.0, 0.0));
        let dy = rot.apply_inverse(Vec3::new(0.0, 1.0 / view.fy, 0.0));
        let b = self.bounds;
        let t = self.tables;
        let (lot, grass, fog_c) = (t.lot, t.grass, t.fog_color);
        // Casts to u8 and u16 saturate, which is the clamp at 0 (NaN included) and at the
        // table's end, in fewer instructions than an explicit clamp before a cast to i32.
        let fog = |d: f32| t.fog[usize::from((d as u16).min((FOG_LUT - 1) as u16))];
        let sky_lut = |s: f32| t.sky[usize::from((s * (SKY_LUT - 1) as f32) as u8)];
        // Per row, in a loop of its own that vectorises: ray lengths, their reciprocals, and
        // depth in metres from the rasterizer's reciprocal depth.
        let (mut lens, mut invs) = (vec![0.0f32; w], vec![0.0f32; w]);
        for (r, (rgb_row, depth_row)) in rgb
            .chunks_exact_mut(3 * w)
            .zip(depth.chunks_exact_mut(w))
            .enumerate()
        {
            let y = y0 + r;
            let v2 = ((y as f32 + 0.5 - view.cy) / view.fy).powi(2);
            let one_v2 = 1.0 + v2;
            let per_pixel = lens
                .iter_mut()
                .zip(invs.iter_mut())
                .zip(self.u2.iter().zip(depth_row.iter_mut()));
            for ((len, inv), (u2, z)) in per_pixel {
                *len = (one_v2 + u2).sqrt();
                *inv = 1.0 / *len;
                *z = to_metres(*z);
            }
            let mut here = d0 + dx * 0.5 + dy * (y as f32 + 0.5);
            let pixels = rgb_row
                .chunks_exact_mut(3)
                .zip(depth_row.iter_mut())
                .zip(lens.iter().zip(&invs));
            for ((px, z), (&len, &inv)) in pixels {
                // Near geometry is in clear air (the drawn colour stands); the sky's infinite
                // depth is never near.
                let d = *z * len;
                if d < t.clear {
                    here += dx;
                    continue;
                }
                let c = if *z < f32::INFINITY {
                    let f = fog(d);
                    if f == 0 {
                        here += dx;
                        continue;
                    }
                    blend([px[0], px[1], px[2]], fog_c, f)
                } else if here.z < -1e-4 && o.z > 0.0 {
                    // The ground plane: lots inside the town, fields beyond.
                    let t = -o.z / here.z;
                    let (gx, gy) = (o.x + here.x * t, o.y + here.y * t);
                    let inside = gx > b[0] && gx < b[2] && gy > b[1] && gy < b[3];
                    *z = t;
                    blend(if inside { lot } else { grass }, fog_c, fog(t * len))
                } else if self.sun_in_view && here.dot(l.sun) * inv > 0.96 {
                    u8c(l.rainy(l.sky(here * inv)))
                } else {
                    sky_lut(here.z * inv)
                };
                here += dx;
                px.copy_from_slice(&c);
            }
        }
    }
}

/// Weathers whose tables each thread keeps (about 5 KB each): enough for the worlds of a
/// typical vectorised run, each with its own weather, stepped on a few threads.
pub(super) const TABLES_KEPT: usize = 64;

const FOG_LUT: usize = 2048;
const SKY_LUT: usize = 256;

fn hash32(a: u32, b: u32, seed: u32) -> u32 {
    let mut h = a.wrapping_mul(0x9E37_79B1) ^ b.wrapping_mul(0x85EB_CA77) ^ seed;
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^ (h >> 13)
}
