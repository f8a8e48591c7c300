//! One episode's world: the town, its actors, the UAV and the scorer, stepped at 5 Hz with
//! 25 Hz control ticks in between.

use crate::actors::{Actor, Actors};
use crate::episode::{
    base_instruction, episode_actors, EpisodeSpec, InitialOffset, StartSide, Weather, SPEC_VERSION,
};
use crate::error::{invalid, CoreError, Result};
use crate::expert::{Expert, ExpertMode};
use crate::feed::CameraFeed;
use crate::geometry::{relative_pose, CameraModel, Pose4};
use crate::measures::{count_lookalikes, MeasureAccumulator};
pub use crate::protocol::CHUNK_LEN;
use crate::protocol::{CollisionRule, Protocol, StateRule, CONTROL_HZ, TICKS_PER_STEP};
use crate::render::{
    render_camera_into, render_topdown, static_mesh, topdown_markers, Frame, RenderOptions, Scene,
};
use crate::rng::Rng;
use crate::scoring::{
    DistanceCategory, EpisodeResult, EpisodeScorer, ScoringRules, StepScore, Termination,
};
use crate::town::Town;
use crate::uav::{body_velocity, CollisionKind, Uav, UavLimits};
use crate::visibility::{target_visibility, Visibility};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Sides of a top-down map, pixels: smaller shows nothing, larger is a mistake, not a map.
pub const TOPDOWN_MIN_PX: usize = 64;
pub const TOPDOWN_MAX_PX: usize = 8192;

/// One action chunk: `CHUNK_LEN` x `[dx, dy, dz, dyaw]`.
pub type Chunk = [[f32; 4]; CHUNK_LEN];

/// Actions beyond this magnitude (metres / radians) are not physical and count as invalid control.
pub const MAX_ACTION_MAGNITUDE: f32 = 1.0e4;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    pub control_hz: f32,
    /// Control ticks executed per observation (5 at 25 Hz gives 5 Hz observations).
    pub ticks_per_step: usize,
    pub camera: CameraModel,
    pub limits: UavLimits,
    /// Render the policy's camera feed after every step (4-frame history).
    pub images: bool,
    /// 2x2 supersampling of the feed.
    pub antialias: bool,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            control_hz: CONTROL_HZ,
            ticks_per_step: TICKS_PER_STEP,
            camera: CameraModel::default(),
            limits: UavLimits::default(),
            images: false,
            antialias: false,
        }
    }
}

impl WorldConfig {
    pub fn dt(&self) -> f32 {
        1.0 / self.control_hz
    }

    pub fn validate(&self) -> Result<()> {
        if !(1..=CHUNK_LEN).contains(&self.ticks_per_step) {
            return Err(crate::error::invalid(
                "ticks_per_step",
                self.ticks_per_step,
                &format!("an integer in [1, {CHUNK_LEN}]"),
            ));
        }
        if !(self.control_hz.is_finite() && self.control_hz > 0.0) {
            return Err(crate::error::invalid(
                "control_hz",
                self.control_hz,
                "a frequency > 0",
            ));
        }
        Ok(())
    }
}

/// What one step returns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepOutput {
    pub step: u32,
    /// `S_t = [vx, vy, vz, yaw_rate]`, body frame, as the protocol's [`StateRule`] measures it.
    pub state: [f32; 4],
    /// `P_t = [dx, dy, dz, dyaw]` of the target in the UAV body frame.
    pub target_pose: [f32; 4],
    pub score: StepScore,
    pub visibility: Visibility,
    pub termination: Termination,
    pub collision: Option<CollisionKind>,
    pub uav: Pose4,
    pub target_world: Pose4,
    /// The target's projected box in policy-frame pixels (x0, y0, x1, y1; letterbox included),
    /// clipped to the image; `visibility.bbox` is the same box in native pixels.
    pub bbox_policy: Option<[f32; 4]>,
    /// The target's visible-pixel fraction in the rendered frame (when images are on).
    pub pixel_visible_fraction: Option<f32>,
}

impl StepOutput {
    pub fn done(&self) -> bool {
        self.termination != Termination::Running
    }
}

/// Whether a chunk is a valid control: finite and physically bounded.
pub fn chunk_is_valid(chunk: &[[f32; 4]]) -> bool {
    chunk
        .iter()
        .flatten()
        .all(|v| v.is_finite() && v.abs() <= MAX_ACTION_MAGNITUDE)
}

pub struct World {
    pub town: Arc<Town>,
    pub spec: EpisodeSpec,
    pub config: WorldConfig,
    pub actors: Actors,
    pub uav: Uav,
    pub scorer: EpisodeScorer,
    /// The per-episode measures beyond SR and ATF, fed every step.
    pub measures: MeasureAccumulator,
    traffic: Rng,
    expert: Expert,
    feed: Option<CameraFeed>,
    last: StepOutput,
}

impl World {
    pub fn new(spec: EpisodeSpec, config: WorldConfig) -> Result<Self> {
        spec.validate()?;
        config.validate()?;
        let town = Town::get(&spec.town, spec.protocol.roads)?;
        let actors = episode_actors(&town, spec.seed, spec.target, &spec.protocol);
        let target = &actors.list[spec.target];
        let start = spec.offset.anchor(&spec.protocol.start, target);
        Self::assemble(spec, config, town, actors, start)
    }

    /// A world over a hand-made scene: `actors` in `town` (see [`Town::hand_made`] and
    /// [`Actors::park`]), tracking actor `target` at `distance` under `protocol`, with the UAV
    /// starting at `uav`. It steps and scores exactly as a sampled episode does, so that tests
    /// can place what they score.
    ///
    /// Its spec names the scoring (target type, category, protocol) but not the scene: seed 0,
    /// the default weather, a zero start offset; [`World::new`] cannot rebuild it from that.
    pub fn from_scene(
        town: Arc<Town>,
        actors: Actors,
        target: usize,
        uav: Pose4,
        distance: DistanceCategory,
        protocol: Protocol,
        config: WorldConfig,
    ) -> Result<Self> {
        config.validate()?;
        protocol.validate()?;
        let Some(t) = actors.list.get(target) else {
            return Err(invalid(
                "target",
                target,
                &format!("an actor index in [0, {})", actors.list.len()),
            ));
        };
        if ![uav.x, uav.y, uav.z, uav.yaw].iter().all(|v| v.is_finite()) {
            return Err(invalid("uav", format!("{uav:?}"), "a finite pose"));
        }
        let phrase = t.attrs.phrase();
        let spec = EpisodeSpec {
            version: SPEC_VERSION,
            town: town.name.clone(),
            seed: 0,
            target_type: t.attrs.kind.target_type(),
            distance,
            target,
            instruction: base_instruction(&phrase, distance),
            phrase,
            offset: InitialOffset {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                side: StartSide::Rear,
                yaw_deg: 0.0,
            },
            weather: Weather::default(),
            protocol,
        };
        Self::assemble(spec, config, town, actors, uav)
    }

    /// The world of a checked spec, its town and actors, with the UAV at `start`.
    fn assemble(
        spec: EpisodeSpec,
        mut config: WorldConfig,
        town: Arc<Town>,
        actors: Actors,
        start: Pose4,
    ) -> Result<Self> {
        config.limits.min_altitude = spec.protocol.min_altitude;
        let target = &actors.list[spec.target];
        let rules = ScoringRules::of(&spec.protocol, spec.target_type, spec.distance);
        let expert = Expert::new(spec.seed, target.pose.yaw);
        let lookalikes = count_lookalikes(
            &config.camera,
            &start,
            &town.scene,
            &actors.list,
            spec.target,
            &spec.phrase,
        );
        let measures =
            MeasureAccumulator::new(spec.target_type, spec.distance, &config.camera, lookalikes);
        let mut world = Self {
            scorer: EpisodeScorer::new(rules),
            measures,
            traffic: Rng::stream(spec.seed, "traffic"),
            uav: Uav::new(start),
            town,
            actors,
            config,
            expert,
            feed: config.images.then(|| {
                CameraFeed::new(
                    &config.camera,
                    RenderOptions {
                        antialias: config.antialias,
                        ..RenderOptions::default()
                    },
                )
            }),
            last: StepOutput::default(),
            spec,
        };
        // The start is scored as a preview (what a step here would see); it counts for nothing.
        let v = world.visibility();
        let distance = (world.uav.pose.position() - world.target().pose.position()).length();
        let in_range = rules.in_range(distance);
        let in_fov = v.in_view(world.spec.protocol.fov);
        let preview = StepScore {
            valid_control: true,
            in_fov,
            visible_fraction: v.visible_fraction,
            distance,
            in_range,
            tracked: in_fov && v.visible_fraction > 0.0 && in_range,
            consecutive_misses: 0,
        };
        world.capture();
        world.last = world.observe(preview, v);
        Ok(world)
    }

    pub fn target(&self) -> &Actor {
        &self.actors.list[self.spec.target]
    }

    pub fn last(&self) -> &StepOutput {
        &self.last
    }

    pub fn done(&self) -> bool {
        self.scorer.done()
    }

    /// Renders the newest frame of the camera feed (when images are on).
    fn capture(&mut self) {
        if let Some(feed) = &mut self.feed {
            let seed = self.spec.seed ^ u64::from(self.scorer.steps).wrapping_mul(0x9E37_79B9);
            feed.capture(
                &self.town,
                &self.actors.list,
                self.spec.target,
                &self.spec.weather,
                &self.config.camera,
                &self.uav.pose,
                seed,
            );
        }
    }

    /// The policy's 4-frame history (t-3 .. t), uint8 [4, 224, 224, 3] flattened.
    pub fn images(&self) -> Option<&[u8]> {
        self.feed.as_ref().map(|f| f.images())
    }

    /// Renders the camera view now (any size and options), without touching the feed.
    pub fn render(&self, opts: &RenderOptions) -> Frame {
        let mut frame = Frame::default();
        self.render_into(opts, &mut frame);
        frame
    }

    /// Like [`World::render`], reusing `frame`'s buffers.
    pub fn render_into(&self, opts: &RenderOptions, frame: &mut Frame) {
        let mesh = static_mesh(&self.town);
        let scene = Scene {
            mesh: &mesh,
            bounds: self.town.bounds,
            actors: &self.actors.list,
            weather: &self.spec.weather,
            overlay: None,
            frame_seed: self.spec.seed,
        };
        render_camera_into(&scene, &self.config.camera, &self.uav.pose, opts, frame);
    }

    /// Seconds to render the current view `frames` times, frame-parallel on `threads` threads
    /// (0 = all cores), after one frame that warms the static mesh cache: the renderer's
    /// throughput without Python in the loop.
    pub fn time_renders(&self, opts: &RenderOptions, frames: usize, threads: usize) -> Result<f64> {
        use rayon::prelude::*;
        self.render(opts);
        let pool = crate::runner::pool(threads)?;
        let t0 = std::time::Instant::now();
        pool.install(|| {
            (0..frames)
                .into_par_iter()
                .for_each_init(Frame::default, |frame, _| {
                    self.render_into(opts, frame);
                    std::hint::black_box(&frame.rgb);
                })
        });
        Ok(t0.elapsed().as_secs_f64())
    }

    /// A top-down map of the town (north up, `size` pixels square) with the actors, the target
    /// ringed and the UAV as an arrow.
    pub fn render_topdown(&self, size: usize) -> Result<Frame> {
        if !(TOPDOWN_MIN_PX..=TOPDOWN_MAX_PX).contains(&size) {
            return Err(crate::error::invalid(
                "size",
                size,
                &format!("a side in [{TOPDOWN_MIN_PX}, {TOPDOWN_MAX_PX}] pixels"),
            ));
        }
        let mesh = static_mesh(&self.town);
        let b = self.town.bounds;
        let metres_per_px = (b[2] - b[0]).max(b[3] - b[1]) / size as f32;
        let markers = topdown_markers(
            &self.uav.pose,
            &self.target().pose,
            (metres_per_px * 4.0).max(1.0),
        );
        let noon = crate::episode::Weather {
            sun_altitude_angle: 75.0,
            ..Default::default()
        };
        let scene = Scene {
            mesh: &mesh,
            bounds: b,
            actors: &self.actors.list,
            weather: &noon,
            overlay: Some(&markers),
            frame_seed: 0,
        };
        Ok(render_topdown(&scene, size))
    }

    fn visibility(&self) -> Visibility {
        target_visibility(
            &self.config.camera,
            &self.uav.pose,
            &self.town.scene,
            &self.actors.list,
            self.spec.target,
        )
    }

    fn observe(&self, score: StepScore, vis: Visibility) -> StepOutput {
        let t = self.target();
        StepOutput {
            step: self.scorer.steps,
            state: self.uav.state,
            target_pose: relative_pose(&self.uav.pose, &t.pose),
            score,
            visibility: vis,
            termination: self.scorer.termination,
            collision: self.uav.collision,
            uav: self.uav.pose,
            target_world: t.pose,
            bbox_policy: vis.bbox.map(|b| self.config.camera.box_to_policy(b)),
            pixel_visible_fraction: self.feed.as_ref().map(|f| f.pixel_fraction),
        }
    }

    /// Executes the first `ticks_per_step` displacements of `chunk` and scores the step.
    ///
    /// A chunk with NaN, Inf or absurd values is an invalid control: the UAV holds its pose,
    /// the step is untracked, and the episode goes on.
    pub fn step(&mut self, chunk: &[[f32; 4]]) -> Result<StepOutput> {
        if chunk.len() != CHUNK_LEN {
            return Err(CoreError::ActionShape {
                got: format!("[{}, 4]", chunk.len()),
                expected: format!("[{CHUNK_LEN}, 4]"),
            });
        }
        if self.done() {
            return Err(CoreError::EpisodeNotRunning(format!(
                "it ended with {:?} at step {}; call reset",
                self.scorer.termination, self.scorer.steps
            )));
        }
        let valid = chunk_is_valid(chunk);
        let origin = self.uav.pose;
        let dt = self.config.dt();
        // Contact is per step: under the untracked rule the episode goes on after one.
        self.uav.collision = None;
        let radius = self.config.limits.radius;
        let target_before = self.target().pose.position();
        let mut ticks = 0usize;
        for offset in chunk.iter().take(self.config.ticks_per_step) {
            self.actors.tick(&self.town, dt, &mut self.traffic);
            ticks += 1;
            if let Some(kind) = self.uav.hit_by_actor(&self.actors.list, radius) {
                self.uav.collision = Some(kind);
                self.uav.state = [0.0; 4];
                if self.spec.protocol.collisions == CollisionRule::Untracked {
                    self.uav
                        .push_out_of_actors(&self.actors.list, radius, &self.town.scene);
                }
                break;
            }
            let desired = if valid {
                origin.compose(*offset)
            } else {
                origin
            };
            self.uav.tick(
                &desired,
                &self.config.limits,
                &self.town.scene,
                &self.actors.list,
                dt,
            );
            if self.uav.collision.is_some() {
                break;
            }
        }
        if self.spec.protocol.state == StateRule::ControlStep {
            self.uav.state = body_velocity(
                &origin,
                &self.uav.pose,
                self.config.ticks_per_step as f32 * dt,
            );
        }
        let distance = (self.uav.pose.position() - self.target().pose.position()).length();
        let vis = self.visibility();
        let score = self.scorer.record(
            valid,
            vis.in_view(self.spec.protocol.fov),
            vis.visible_fraction,
            distance,
            self.uav.collision.is_some(),
        );
        let moved = (self.target().pose.position() - target_before).length();
        self.measures
            .record(&score, vis.bbox, moved, ticks as f32 * dt);
        self.capture();
        self.last = self.observe(score, vis);
        Ok(self.last)
    }

    /// The privileged expert's chunk for the current state.
    pub fn expert_chunk(&mut self, mode: ExpertMode) -> Chunk {
        self.expert_plan(mode, false).0
    }

    /// The expert's chunk to execute and its continuous plan beside it (see
    /// [`Expert::plan`]); the chunk is the one [`World::expert_chunk`] gives.
    pub fn expert_chunk_and_plan(&mut self, mode: ExpertMode) -> (Chunk, Chunk) {
        let (chunk, plan) = self.expert_plan(mode, true);
        (chunk, plan.unwrap_or(chunk))
    }

    fn expert_plan(&mut self, mode: ExpertMode, with_plan: bool) -> (Chunk, Option<Chunk>) {
        let seen = self.last.visibility.visible_fraction;
        self.expert.plan(
            mode,
            with_plan,
            &self.town,
            &self.actors.list,
            self.spec.target,
            &self.uav.pose,
            seen,
            &self.spec,
            &self.config,
        )
    }

    /// The newest frame of the policy's history (frame t, as the harness feeds it), uint8
    /// HWC, when images are on.
    pub fn current_frame(&self) -> Option<&[u8]> {
        let s = self.config.camera.policy_size as usize;
        let len = s * s * 3;
        self.images().map(|f| &f[f.len() - len..])
    }

    pub fn result(&self) -> EpisodeResult {
        EpisodeResult {
            town: self.spec.town.clone(),
            seed: self.spec.seed,
            target_type: self.spec.target_type,
            distance: self.spec.distance,
            instruction: self.spec.instruction.clone(),
            steps: self.scorer.steps,
            tracked_steps: self.scorer.tracked_steps,
            success: self.scorer.termination == Termination::Success,
            termination: self.scorer.termination,
            collision: self.scorer.contact_steps > 0,
            contact_steps: self.scorer.contact_steps,
            invalid_controls: self.scorer.invalid_controls,
            measures: self.measures.measures(),
        }
    }
}
