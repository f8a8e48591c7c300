//! Dataset collection: which episodes a collection holds, and one episode of a built-in expert
//! recorded step by step (frame, state, chunks, target pose, UAV pose, tracked flag).
//!
//! A collection is an endless, deterministic sequence of episodes. Episode `k` is the slot of
//! the core's suite grid (see [`crate::suite`]) under the suite name [`COLLECT_SUITE`], a name
//! no evaluation suite uses, so that its spec seed is a hash no suite episode shares: cell
//! `k mod 6` of the six standard cells, that cell's episode `k div 6`, spread round-robin over
//! the collection's towns exactly as a suite spreads it. Episode `k` therefore depends only on
//! (seed, k, towns, protocol), whatever the collection's size; a resumed collection and an
//! uninterrupted one hold the same episodes.
//!
//! Row `t` of a recording is what the policy saw at observation `t` (the current policy frame,
//! `S_t`, `P_t`, the target's box in that frame, the UAV pose, whether that observation was
//! tracked) and the chunk flown from it; the last observation, after the episode ended, has
//! no chunk and no row.

use crate::episode::EpisodeSpec;
use crate::error::Result;
use crate::expert::ExpertMode;
use crate::protocol::{Protocol, CHUNK_LEN};
use crate::render::{Frame, RenderOptions};
use crate::rng::Rng;
use crate::runner::pool;
use crate::scoring::EpisodeResult;
use crate::servo::{servo_chunk, ServoGoal, NOISE_AXES};
use crate::suite::{Cell, Slot, SuiteEpisode, SuiteGrid};
use crate::world::{StepOutput, World, WorldConfig};
use rayon::prelude::*;

/// The suite name of collection seeds (distinct from `seen`, `unseen` and `zero-shot`).
pub const COLLECT_SUITE: &str = "collect";

/// Episode `k`'s place in a collection over `towns` (not empty).
pub fn collection_slot(k: u64, towns: &[String]) -> Slot {
    let cells = Cell::standard();
    let n_cells = cells.len() as u64;
    let cell = (k % n_cells) as usize;
    let j = k / n_cells;
    let n = towns.len() as u64;
    let town = &towns[((cell as u64 + j) % n) as usize];
    let index = (j / n) as u32;
    Slot {
        key: format!("{COLLECT_SUITE}/{town}/{}/{index:04}", cells[cell].label),
        town: town.clone(),
        cell,
        index,
    }
}

/// The specs of collection episodes `start .. start + count`, sampled in parallel, in order.
pub fn collection_specs(
    towns: &[String],
    seed: u64,
    start: u64,
    count: usize,
    protocol: &Protocol,
    threads: usize,
) -> Result<Vec<SuiteEpisode>> {
    let grid = SuiteGrid {
        suite: COLLECT_SUITE.into(),
        towns: towns.to_vec(),
        cells: Cell::standard(),
        episodes_per_cell: 1,
        seed,
        protocol: *protocol,
    };
    grid.validate()?;
    let slots: Vec<Slot> = (start..start + count as u64)
        .map(|k| collection_slot(k, towns))
        .collect();
    pool(threads)?.install(|| {
        slots
            .into_par_iter()
            .map(|slot| {
                let spec = grid.sample(&slot)?;
                Ok(SuiteEpisode { slot, spec })
            })
            .collect()
    })
}

/// Who flies a recorded episode. Every row is labelled by the clean expert's plan from the
/// state it reached, whoever flew it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The expert in one of its modes.
    Expert(ExpertMode),
    /// The servo baseline (ours) on the true pose with [`SERVO_SOURCE_NOISE_M`] of noise per
    /// step: a pursuit's states (the target behind, small, off centre), not the expert's.
    Servo,
}

/// The per-step pose noise of the [`Source::Servo`] source, metres, scaled per axis by
/// [`NOISE_AXES`] as `servo:noise=` is.
pub const SERVO_SOURCE_NOISE_M: f32 = 1.0;

impl std::str::FromStr for Source {
    type Err = crate::CoreError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "servo" => Ok(Self::Servo),
            _ => s.parse::<ExpertMode>().map(Self::Expert).map_err(|_| {
                crate::error::invalid(
                    "source",
                    format!("{s:?}"),
                    "\"expert\", \"perturbed\", \"wander\" or \"servo\"",
                )
            }),
        }
    }
}

/// One recorded episode: `steps` rows, each array row-major.
#[derive(Clone, Debug)]
pub struct Recording {
    pub spec: EpisodeSpec,
    pub source: Source,
    /// The current policy frame of each row, uint8 `[steps, 224, 224, 3]`.
    pub frames: Vec<u8>,
    /// The same view as the native 800x600 camera frame, uint8 `[steps, 600, 800, 3]`, when
    /// asked for (the paper's HDF5 resolution); empty otherwise.
    pub native_frames: Vec<u8>,
    /// `S_t`, `[steps, 4]`.
    pub state: Vec<f32>,
    /// The executed chunk (what was passed to [`World::step`]), `[steps, 25, 4]`.
    pub action: Vec<f32>,
    /// The clean expert's continuous plan from the same state, `[steps, 25, 4]`: `action`
    /// before quantisation for the expert, the unperturbed answer for the perturbed expert.
    pub plan: Vec<f32>,
    /// `P_t`, the target in the UAV body frame, `[steps, 4]`.
    pub target_pose: Vec<f32>,
    /// The target's projected box in the row's policy frame (x0, y0, x1, y1 in pixels,
    /// letterbox included), `[steps, 4]`; all zeros (a box of no size) where the target is not
    /// in view: outside the camera's field of view, or hidden whole. The grounding head's label.
    pub target_box: Vec<f32>,
    /// The UAV's absolute pose (x, y, z, yaw), `[steps, 4]`.
    pub uav_pose: Vec<f32>,
    /// Whether observation `t` was tracked (row 0: the start preview).
    pub tracked: Vec<bool>,
    pub result: EpisodeResult,
}

impl Recording {
    /// The number of rows.
    pub fn steps(&self) -> usize {
        self.tracked.len()
    }
}

/// Runs one episode flown by `source` and records every step. The world renders
/// its policy feed exactly as the harness's worlds do (`config.images` is forced on); with
/// `native`, each row's view is also rendered at the camera's native 800x600.
pub fn record_episode(
    spec: &EpisodeSpec,
    source: Source,
    config: &WorldConfig,
    native: bool,
) -> Result<Recording> {
    let config = WorldConfig {
        images: true,
        ..*config
    };
    let mut world = World::new(spec.clone(), config)?;
    let horizon = spec.protocol.horizon as usize;
    let s = config.camera.policy_size as usize;
    let frame_len = s * s * 3;
    let mut rec = Recording {
        spec: spec.clone(),
        source,
        frames: Vec::with_capacity(horizon * frame_len),
        native_frames: Vec::new(),
        state: Vec::with_capacity(horizon * 4),
        action: Vec::with_capacity(horizon * CHUNK_LEN * 4),
        plan: Vec::with_capacity(horizon * CHUNK_LEN * 4),
        target_pose: Vec::with_capacity(horizon * 4),
        target_box: Vec::with_capacity(horizon * 4),
        uav_pose: Vec::with_capacity(horizon * 4),
        tracked: Vec::with_capacity(horizon),
        result: world.result(),
    };
    let native_view = RenderOptions {
        native: true,
        ..RenderOptions::default()
    };
    let mut native_frame = Frame::default();
    let goal = ServoGoal::of(spec.target_type, spec.distance);
    let mut noise = Rng::stream(spec.seed, "servo-source");
    let mut previous = None;
    while !world.done() {
        let obs = *world.last();
        if let Some(frame) = world.current_frame() {
            rec.frames.extend_from_slice(frame);
        }
        if native {
            world.render_into(&native_view, &mut native_frame);
            rec.native_frames.extend_from_slice(&native_frame.rgb);
        }
        rec.state.extend_from_slice(&obs.state);
        rec.target_pose.extend_from_slice(&obs.target_pose);
        rec.target_box.extend_from_slice(&visible_box(&obs));
        rec.uav_pose
            .extend_from_slice(&[obs.uav.x, obs.uav.y, obs.uav.z, obs.uav.yaw]);
        rec.tracked.push(obs.score.tracked);
        let (chunk, plan) = match source {
            Source::Expert(mode) => world.expert_chunk_and_plan(mode),
            Source::Servo => {
                let estimate: [f32; 4] = std::array::from_fn(|k| {
                    obs.target_pose[k] + SERVO_SOURCE_NOISE_M * NOISE_AXES[k] * noise.normal()
                });
                let chunk = servo_chunk(estimate, previous, goal);
                previous = Some(estimate);
                (chunk, world.expert_chunk_and_plan(ExpertMode::Expert).1)
            }
        };
        rec.action.extend(chunk.iter().flatten());
        rec.plan.extend(plan.iter().flatten());
        world.step(&chunk)?;
    }
    rec.result = world.result();
    Ok(rec)
}

/// The target's box in the policy frame when it is in view (in the field of view and not
/// hidden whole), else zeros.
pub fn visible_box(obs: &StepOutput) -> [f32; 4] {
    match obs.bbox_policy {
        Some(b) if obs.score.in_fov && obs.score.visible_fraction > 0.0 => b,
        _ => [0.0; 4],
    }
}

/// Records many episodes in parallel on `threads` threads (0 = all cores); recordings come
/// back in the order of `episodes` and are the same for any thread count.
pub fn record_episodes(
    episodes: &[(EpisodeSpec, Source)],
    config: &WorldConfig,
    threads: usize,
    native: bool,
) -> Result<Vec<Recording>> {
    pool(threads)?.install(|| {
        episodes
            .par_iter()
            .map(|(spec, source)| record_episode(spec, *source, config, native))
            .collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actors::TargetType;
    use crate::runner::{run_episode, BuiltinPolicy};
    use crate::scoring::DistanceCategory;
    use crate::town::SEEN_TOWNS;

    fn seen() -> Vec<String> {
        SEEN_TOWNS.iter().map(|t| t.to_string()).collect()
    }

    fn short() -> Protocol {
        Protocol {
            horizon: 12,
            ..Protocol::default()
        }
    }

    /// A short episode of a close vehicle in Town05.
    fn close_vehicle() -> EpisodeSpec {
        EpisodeSpec::sample_for(
            "Town05",
            3,
            TargetType::Vehicle,
            DistanceCategory::Close,
            &short(),
            None,
        )
        .unwrap()
    }

    #[test]
    fn slots_cycle_cells_then_towns() {
        let towns = seen();
        let keys: Vec<String> = (0..8).map(|k| collection_slot(k, &towns).key).collect();
        assert_eq!(keys[0], "collect/Town02/vehicle/close/0000");
        assert_eq!(keys[1], "collect/Town05/vehicle/suitable/0000");
        assert_eq!(keys[6], "collect/Town05/vehicle/close/0000");
        // Cell 0's episodes visit every town before any repeats.
        let first: Vec<String> = (0..5)
            .map(|j| collection_slot(6 * j, &towns).town)
            .collect();
        assert_eq!(first, towns);
        assert_eq!(collection_slot(30, &towns).index, 1);
    }

    #[test]
    fn specs_depend_on_the_episode_number_only() {
        let towns = seen();
        let all = collection_specs(&towns, 7, 0, 8, &short(), 0).unwrap();
        let tail = collection_specs(&towns, 7, 5, 3, &short(), 1).unwrap();
        assert_eq!(&all[5..], &tail[..]);
        let other = collection_specs(&towns, 8, 0, 8, &short(), 0).unwrap();
        assert_ne!(all[0].spec.seed, other[0].spec.seed);
    }

    #[test]
    fn a_recording_replays_the_builtin_policy() {
        let spec = close_vehicle();
        let config = WorldConfig::default();
        for (mode, policy) in [
            (ExpertMode::Expert, BuiltinPolicy::Expert),
            (ExpertMode::Perturbed, BuiltinPolicy::Perturbed),
            (ExpertMode::Wander, BuiltinPolicy::Wander),
        ] {
            let rec = record_episode(&spec, Source::Expert(mode), &config, false).unwrap();
            let n = rec.steps();
            assert_eq!(n as u32, rec.result.steps);
            assert_eq!(rec.frames.len(), n * 224 * 224 * 3);
            assert_eq!(rec.action.len(), n * CHUNK_LEN * 4);
            assert_eq!(rec.plan.len(), rec.action.len());
            assert_eq!(rec.target_box.len(), n * 4);
            // The start is in view: its box lies inside the letterboxed 224 x 168 picture.
            let b = &rec.target_box[..4];
            assert!(b[0] >= 0.0 && b[0] < b[2] && b[2] <= 224.0, "{b:?}");
            assert!(b[1] >= 28.0 && b[1] < b[3] && b[3] <= 196.0, "{b:?}");
            // Recording changes nothing of the episode: the same result as the plain run.
            assert_eq!(rec.result, run_episode(&spec, policy, &config).unwrap());
            let again = record_episodes(&[(spec.clone(), Source::Expert(mode))], &config, 2, false)
                .unwrap();
            assert_eq!(again[0].frames, rec.frames);
            assert_eq!(again[0].action, rec.action);
            // Both modes store the clean expert's continuous plan: not the quantised chunk,
            // not the perturbed one.
            assert_ne!(rec.plan, rec.action, "the executed chunk equals the plan");
        }
    }

    #[test]
    fn the_servo_source_flies_a_pursuit_labelled_by_the_expert() {
        let spec = close_vehicle();
        let config = WorldConfig::default();
        let rec = record_episode(&spec, Source::Servo, &config, false).unwrap();
        let expert =
            record_episode(&spec, Source::Expert(ExpertMode::Expert), &config, false).unwrap();
        assert_eq!(rec.source, "servo".parse::<Source>().unwrap());
        assert_ne!(rec.action, expert.action, "the servo flies, not the expert");
        assert_ne!(rec.plan, rec.action, "labelled by the expert's plan");
        let again = record_episode(&spec, Source::Servo, &config, false).unwrap();
        assert_eq!((again.action, again.frames), (rec.action, rec.frames));
        assert!("hover".parse::<Source>().is_err());
    }

    #[test]
    fn native_frames_are_the_rows_views_at_800x600() {
        let spec = EpisodeSpec::sample_for(
            "Town02",
            4,
            TargetType::Pedestrian,
            DistanceCategory::Far,
            &Protocol {
                horizon: 3,
                ..Protocol::default()
            },
            None,
        )
        .unwrap();
        let config = WorldConfig::default();
        let plain =
            record_episode(&spec, Source::Expert(ExpertMode::Expert), &config, false).unwrap();
        let rec = record_episode(&spec, Source::Expert(ExpertMode::Expert), &config, true).unwrap();
        assert!(plain.native_frames.is_empty());
        assert_eq!(rec.native_frames.len(), rec.steps() * 600 * 800 * 3);
        // Rendering the native view changes nothing else.
        assert_eq!((rec.frames, rec.action), (plain.frames, plain.action));
        // Row 0 is the start view, as a fresh world renders it.
        let world = World::new(spec, WorldConfig::default()).unwrap();
        let start = world.render(&RenderOptions {
            native: true,
            ..RenderOptions::default()
        });
        assert_eq!(&rec.native_frames[..600 * 800 * 3], &start.rgb[..]);
    }
}
