//! The privileged expert of the paper's data collection: it knows the target's true state,
//! holds the sampled anchor pose behind and above it, feeds the target's velocity forward,
//! yaws to keep it centred and avoids obstacles with an artificial potential field (APF).
//!
//! `Expert` mode quantises each tick's step to multiples of the human demonstrations' step
//! sizes (error feedback keeps the sum on track); `Perturbed` mode adds continuous noise with
//! a regression of coefficient 0.6 toward the anchor, and the APF suspends the noise near
//! obstacles. `Wander` mode (ours, not the paper's) holds a slowly drifting offset from the
//! anchor and from facing the target, so that a collection shows the target off centre, from
//! the side and too near or too far, each state labelled by the clean expert's plan.

use crate::actors::{Actor, TargetType};
use crate::episode::EpisodeSpec;
use crate::geometry::{wrap_angle, Pose4, Vec3};
pub use crate::protocol::{
    APF_MARGIN_PEDESTRIAN_M as MARGIN_PEDESTRIAN, APF_MARGIN_STATIC_M as MARGIN_STATIC,
    APF_MARGIN_VEHICLE_M as MARGIN_VEHICLE, APF_MAX_REPULSION,
};
use crate::protocol::{
    CHUNK_LEN, MAX_HORIZONTAL_STEP_M, MAX_VERTICAL_STEP_M, MAX_YAW_STEP_DEG,
    PEDESTRIAN_HORIZONTAL_STEP_M, PERTURBATION_REGRESSION as REGRESSION,
};
use crate::rng::Rng;
use crate::town::Town;
use crate::world::{Chunk, WorldConfig};
use serde::{Deserialize, Serialize};

mod avoidance;
use avoidance::{apf, safe_step, traffic_floor, ACTOR_LOOKAHEAD};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExpertMode {
    Expert,
    Perturbed,
    Wander,
}

const TRACKING_GAIN: f32 = 0.5;
/// [`ExpertMode::Wander`]: time constant of the drift, in observation steps (2 s).
const WANDER_STEPS: f32 = 10.0;
/// [`ExpertMode::Wander`]: stationary spread of the yaw drift (26 deg; the camera sees 67.5
/// deg either side).
const WANDER_YAW_RAD: f32 = 0.45;

/// Per-tick step sizes of the human demonstrations.
fn quantum(target: TargetType) -> [f32; 3] {
    let horizontal = match target {
        TargetType::Vehicle => MAX_HORIZONTAL_STEP_M,
        TargetType::Pedestrian => PEDESTRIAN_HORIZONTAL_STEP_M,
    };
    [
        horizontal,
        MAX_VERTICAL_STEP_M,
        MAX_YAW_STEP_DEG.to_radians(),
    ]
}

impl std::str::FromStr for ExpertMode {
    type Err = crate::CoreError;

    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "expert" => Ok(Self::Expert),
            "perturbed" => Ok(Self::Perturbed),
            "wander" => Ok(Self::Wander),
            _ => Err(crate::error::invalid(
                "mode",
                format!("{s:?}"),
                "\"expert\", \"perturbed\" or \"wander\"",
            )),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Expert {
    heading: f32,
    /// Shift of the anchor (m, target heading frame) to a viewpoint from which the target is
    /// visible; chosen while it is hidden, relaxed once it is seen again.
    shift: Vec3,
    /// Error-feedback residual of the quantiser (x, y, z, yaw).
    residual: [f32; 4],
    noise: [f32; 4],
    /// [`ExpertMode::Wander`]'s drift: metres from the anchor (x, y, z in the target heading
    /// frame) and radians from facing the target.
    wander: [f32; 4],
    rng: Rng,
}

/// What one rollout of a plan reads: the scene, the actors near the UAV, the target, the
/// UAV's pose and the episode.
#[derive(Clone, Copy)]
struct Rollout<'a> {
    town: &'a Town,
    near: &'a [&'a Actor],
    target: &'a Actor,
    uav: &'a Pose4,
    spec: &'a EpisodeSpec,
    config: &'a WorldConfig,
}

impl Expert {
    pub fn new(seed: u64, heading: f32) -> Self {
        Self {
            heading,
            shift: Vec3::ZERO,
            residual: [0.0; 4],
            noise: [0.0; 4],
            wander: [0.0; 4],
            rng: Rng::stream(seed, "expert"),
        }
    }

    /// The chunk to execute for the current state (quantised to the human step sizes in
    /// [`ExpertMode::Expert`] mode) and, when `with_plan`, the expert's continuous plan beside
    /// it: the [`ExpertMode::Expert`] controller from the same state without the quantiser,
    /// in either mode. In [`ExpertMode::Perturbed`] mode that is the clean expert's answer to
    /// the state the noise led to (DART's label: perturb what is flown, not what is taught).
    /// The plan leaves the expert's state alone, so the executed chunk is unchanged, bit for
    /// bit. Without `with_plan` the plan is not computed.
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        &mut self,
        mode: ExpertMode,
        with_plan: bool,
        town: &Town,
        actors: &[Actor],
        target: usize,
        uav: &Pose4,
        visible_fraction: f32,
        spec: &EpisodeSpec,
        config: &WorldConfig,
    ) -> (Chunk, Option<Chunk>) {
        let near = self.prepare(town, actors, target, uav, visible_fraction, spec, config);
        let ctx = Rollout {
            town,
            near: &near,
            target: &actors[target],
            uav,
            spec,
            config,
        };
        let executed = self.rollout(mode, true, &ctx);
        let continuous = with_plan.then(|| self.rollout(ExpertMode::Expert, false, &ctx));
        (executed, continuous)
    }

    /// Updates the viewpoint shift and the smoothed heading for this observation; returns the
    /// actors near enough to matter.
    #[allow(clippy::too_many_arguments)]
    fn prepare<'a>(
        &mut self,
        town: &Town,
        actors: &'a [Actor],
        target: usize,
        uav: &Pose4,
        visible_fraction: f32,
        spec: &EpisodeSpec,
        config: &WorldConfig,
    ) -> Vec<&'a Actor> {
        let t = &actors[target];
        if visible_fraction < 0.5 {
            if let Some(shift) = self.find_viewpoint(town, actors, target, spec, &config.limits) {
                self.shift = shift;
            }
        } else {
            self.shift *= 0.9;
        }
        // A smoothed heading: the anchor swings round with the target, but not with every wobble.
        self.heading = wrap_angle(self.heading + 0.35 * wrap_angle(t.pose.yaw - self.heading));
        actors
            .iter()
            .filter(|a| {
                (a.pose.position() - uav.position()).length()
                    < 30.0 + a.velocity.length() * ACTOR_LOOKAHEAD
            })
            .collect()
    }

    /// The 25-tick chunk from the current state. `quantised` applies the quantiser of
    /// [`ExpertMode::Expert`] and commits its residual; without it the rollout is the
    /// continuous plan and changes nothing of the expert's state (in Expert mode).
    fn rollout(&mut self, mode: ExpertMode, quantised: bool, ctx: &Rollout<'_>) -> Chunk {
        let Rollout {
            town,
            near,
            target: t,
            uav,
            spec,
            config,
        } = *ctx;
        let dt = config.dt();
        let limits = &config.limits;
        let q = quantum(spec.target_type);
        let mut chunk = [[0.0f32; 4]; CHUNK_LEN];
        let mut p = *uav;
        let mut base = held_offset(spec, t.half);
        let mut yaw_offset = 0.0;
        if mode == ExpertMode::Wander {
            self.drift(base);
            base += Vec3::new(self.wander[0], self.wander[1], self.wander[2]);
            yaw_offset = self.wander[3];
        }
        let floor = spec.protocol.window(spec.target_type, spec.distance).0;
        let mut prev_anchor =
            self.anchor(town, t.pose.position(), base, limits.min_altitude, floor);
        let mut residual = self.residual;
        for (i, out) in chunk.iter_mut().enumerate() {
            let time = (i + 1) as f32 * dt;
            let centre = t.pose.position() + t.velocity * time;
            let anchor = self.anchor(town, centre, base, limits.min_altitude, floor);
            let regression = match mode {
                ExpertMode::Expert | ExpertMode::Wander => TRACKING_GAIN,
                ExpertMode::Perturbed => REGRESSION,
            };
            let mut step = (anchor - prev_anchor) + (prev_anchor - p.position()) * regression;
            prev_anchor = anchor;
            let (repulsion, near_obstacle) = apf(town, near, p.position(), time, limits.radius);
            if mode == ExpertMode::Perturbed && i < config.ticks_per_step && !near_obstacle {
                for k in 0..4 {
                    self.noise[k] = 0.85 * self.noise[k]
                        + 0.5 * self.rng.normal() * noise_scale(spec.target_type, k);
                }
            }
            let noise = if mode == ExpertMode::Perturbed && !near_obstacle {
                self.noise
            } else {
                [0.0; 4]
            };
            step += repulsion + Vec3::new(noise[0], noise[1], noise[2]);
            let next = p.position() + step;
            let face = (centre.y - next.y).atan2(centre.x - next.x);
            let turn = wrap_angle(face + yaw_offset - p.yaw) + noise[3];
            let mut d = limits.clamp_step([step.x, step.y, step.z, turn]);
            if mode == ExpertMode::Expert && quantised {
                d = quantise(d, &mut residual, q, limits);
            }
            let floor = limits.min_altitude.max(traffic_floor(
                near,
                p.position() + Vec3::new(d[0], d[1], 0.0),
                time,
                limits.radius,
            ));
            if p.z + d[2] < floor {
                d[2] = (floor - p.z).min(limits.max_vertical);
            }
            let safe = safe_step(town, p.position(), Vec3::new(d[0], d[1], d[2]), limits);
            p = Pose4::new(
                p.x + safe.x,
                p.y + safe.y,
                p.z + safe.z,
                wrap_angle(p.yaw + d[3]),
            );
            *out = uav.relative(&p);
            if quantised && i + 1 == config.ticks_per_step {
                self.residual = residual;
            }
        }
        chunk
    }

    /// One observation step of [`ExpertMode::Wander`]'s drift: an AR(1) process per axis with
    /// a time constant of [`WANDER_STEPS`] steps and a stationary spread that grows with the
    /// held offset `base` (a car followed from 8 m drifts further than a pedestrian at 2 m).
    fn drift(&mut self, base: Vec3) {
        let a = (-1.0 / WANDER_STEPS).exp();
        let innovation = (1.0 - a * a).sqrt();
        let horizontal = 0.35 * (base.x * base.x + base.y * base.y).sqrt() + 0.5;
        let sigma = [
            horizontal,
            horizontal,
            0.25 * base.z.abs() + 0.3,
            WANDER_YAW_RAD,
        ];
        for (w, s) in self.wander.iter_mut().zip(sigma) {
            *w = a * *w + innovation * s * self.rng.normal();
        }
    }

    /// The anchor for a target centre: the held offset plus the viewpoint shift in the smoothed
    /// heading frame, kept where the camera sees the target (no steeper than
    /// [`MAX_DEPRESSION_DEG`] below the horizon) and pulled in along the line of sight where a
    /// building or tree would hide it. Where that would come closer than the tracking
    /// window's `floor` (the banded windows), it first looks for the same distance higher up.
    fn anchor(&self, town: &Town, centre: Vec3, base: Vec3, min_altitude: f32, floor: f32) -> Vec3 {
        let frame = Pose4::new(centre.x, centre.y, centre.z, self.heading);
        let place = |o: Vec3| {
            let mut a = frame.body_to_world(limit_depression(o));
            a.z = a.z.max(min_altitude + 0.2);
            a
        };
        let offset = base + self.shift;
        let mut a = place(offset);
        let ray = a - centre;
        let len = ray.length().max(1e-3);
        if let Some(hit) = town.scene.cast_ray(centre, ray, 1.0) {
            let keep = (hit.toi - 1.2 / len).max(0.15);
            if floor > 0.0 && keep * len < floor {
                let raised = [30.0f32, 45.0, MAX_DEPRESSION_DEG]
                    .into_iter()
                    .find_map(|deg| {
                        let p = place(raise(offset, deg.to_radians()));
                        town.scene
                            .cast_ray(centre, p - centre, 1.0)
                            .is_none()
                            .then_some(p)
                    });
                if let Some(p) = raised {
                    return p;
                }
            }
            a = centre + ray * keep;
            a.z = a.z.max(min_altitude + 0.2);
        }
        a
    }
}

/// The offset the expert holds (metres, target heading frame): the episode's start offset,
/// moved along its direction into the protocol's tracking window where it lies outside (the
/// banded windows of the strict protocol start beyond the start table's reach).
fn held_offset(spec: &EpisodeSpec, half: Vec3) -> Vec3 {
    let o = spec
        .offset
        .metres_in_target_frame(&spec.protocol.start, half);
    let (lo, hi) = spec.protocol.window(spec.target_type, spec.distance);
    let margin = (0.15 * (hi - lo)).min(2.0);
    let r = o.length().max(1e-3);
    let want = r.clamp(lo + margin, hi - margin);
    if (want - r).abs() < 1e-6 {
        o
    } else {
        o * (want / r)
    }
}

/// The offset turned up to `elevation` above the horizon at the same length and bearing.
fn raise(o: Vec3, elevation: f32) -> Vec3 {
    let h = (o.x * o.x + o.y * o.y).sqrt().max(1e-3);
    let r = o.length();
    let (s, c) = elevation.sin_cos();
    Vec3::new(o.x / h * r * c, o.y / h * r * c, (r * s).max(o.z))
}

/// The steepest look-down angle the expert allows (the camera sees down to about 76 deg).
pub const MAX_DEPRESSION_DEG: f32 = 60.0;

/// Moves an offset outward horizontally until the target is at most [`MAX_DEPRESSION_DEG`]
/// below the horizon.
fn limit_depression(o: Vec3) -> Vec3 {
    let h = (o.x * o.x + o.y * o.y).sqrt();
    let need = o.z.max(0.0) / MAX_DEPRESSION_DEG.to_radians().tan();
    if h >= need {
        return o;
    }
    let (dx, dy) = if h > 1e-3 {
        (o.x / h, o.y / h)
    } else {
        (-1.0, 0.0)
    };
    Vec3::new(dx * need, dy * need, o.z)
}

impl Expert {
    /// A shift of the anchor from which the target is in plain sight (static scene and other
    /// actors), inside its distance category and in free space; small changes first.
    fn find_viewpoint(
        &self,
        town: &Town,
        actors: &[Actor],
        target: usize,
        spec: &EpisodeSpec,
        limits: &crate::uav::UavLimits,
    ) -> Option<Vec3> {
        let t = &actors[target];
        let base = held_offset(spec, t.half);
        let (d_min, d_max) = spec.protocol.window(spec.target_type, spec.distance);
        let d_max = d_max * 0.9;
        let frame = Pose4::new(t.pose.x, t.pose.y, t.pose.z, self.heading);
        let candidates = [
            self.shift,
            Vec3::new(0.0, 0.0, 3.0),
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::new(0.0, -3.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0),
            base * -0.35,
            base * -0.35 + Vec3::new(0.0, 0.0, 2.0),
            Vec3::new(0.0, 3.0, 3.0),
            Vec3::new(0.0, -3.0, 3.0),
            Vec3::new(0.0, 0.0, 6.0),
            Vec3::new(0.0, 6.0, 2.0),
            Vec3::new(0.0, -6.0, 2.0),
            base * -0.6,
        ];
        let top = t.pose.position() + Vec3::new(0.0, 0.0, t.half.z * 0.8);
        candidates.into_iter().find(|shift| {
            let o = limit_depression(base + *shift);
            let p = frame.body_to_world(o);
            if p.z < limits.min_altitude + 0.2
                || o.length() > d_max
                || o.length() < d_min
                || town.scene.ball_overlaps(p, limits.radius + 0.5)
            {
                return false;
            }
            [t.pose.position(), top].iter().all(|q| {
                let ray = *q - p;
                town.scene.cast_ray(p, ray * 0.98, 1.0).is_none()
                    && !actors.iter().enumerate().any(|(j, a)| {
                        j != target && crate::visibility::actor_blocks(a, p, ray * 0.98)
                    })
            })
        })
    }
}

fn noise_scale(target: TargetType, axis: usize) -> f32 {
    let h = match target {
        TargetType::Vehicle => 0.25,
        TargetType::Pedestrian => 0.08,
    };
    [h, h, 0.06, 0.02][axis]
}

/// Rounds each tick's step to multiples of the quanta, carrying the rounding error forward.
fn quantise(
    d: [f32; 4],
    residual: &mut [f32; 4],
    q: [f32; 3],
    limits: &crate::uav::UavLimits,
) -> [f32; 4] {
    let want = [
        d[0] + residual[0],
        d[1] + residual[1],
        d[2] + residual[2],
        d[3] + residual[3],
    ];
    let h = (want[0] * want[0] + want[1] * want[1]).sqrt();
    let max_h = (limits.max_horizontal / q[0]).floor();
    let n = (h / q[0]).round().min(max_h);
    let (hx, hy) = if h > 1e-6 {
        (want[0] / h * n * q[0], want[1] / h * n * q[0])
    } else {
        (0.0, 0.0)
    };
    let z = (want[2] / q[1]).round().clamp(-1.0, 1.0) * q[1];
    let yaw = (want[3] / q[2]).round().clamp(-1.0, 1.0) * q[2];
    let out = [hx, hy, z, yaw];
    for k in 0..4 {
        // Bound the residual so that a long blocked stretch cannot wind it up.
        residual[k] =
            (want[k] - out[k]).clamp(-2.0 * limits.max_horizontal, 2.0 * limits.max_horizontal);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::uav::UavLimits;

    #[test]
    fn quantiser_uses_multiples_and_tracks_the_sum() {
        let limits = UavLimits::default();
        let q = quantum(TargetType::Pedestrian);
        let mut residual = [0.0; 4];
        let mut sum = [0.0f32; 4];
        for _ in 0..100 {
            let d = quantise([0.037, -0.012, 0.05, 0.01], &mut residual, q, &limits);
            let h = (d[0] * d[0] + d[1] * d[1]).sqrt();
            assert!(((h / 0.1) - (h / 0.1).round()).abs() < 1e-3, "{h}");
            assert!(((d[2] / 0.35) - (d[2] / 0.35).round()).abs() < 1e-4);
            for k in 0..4 {
                sum[k] += d[k];
            }
        }
        assert!(
            (sum[0] - 3.7).abs() < 0.15 && (sum[2] - 5.0).abs() < 0.4,
            "{sum:?}"
        );
    }
}
