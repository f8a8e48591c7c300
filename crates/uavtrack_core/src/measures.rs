//! Per-episode measures beyond SR and ATF, and their aggregation per cell and per slice.
//!
//! Each finished episode reports (see [`Measures`]):
//!
//! * `mean_tracked_distance`: the mean 3-D distance from the UAV to the target's centre over the
//!   tracked steps, metres;
//! * `in_band_share`: the share of tracked steps whose distance lies in the instruction's own
//!   band, `[DistanceFloors::BANDED floor, the category's max]` (both ends inside), whatever the
//!   episode's protocol. Under the nested windows of the default protocol a policy that ignores
//!   the distance word is still tracked at 10 m on a "long distance" instruction; its share
//!   shows it. Under the banded windows every tracked step is in band and the share is 1;
//! * `target_px_height`, `target_px_width`: the mean size of the target's projected box
//!   ([`crate::visibility::projected_bbox`], clipped to the image) in pixels of the 224x224
//!   policy frame, over the tracked steps;
//! * `target_mean_speed`: the target's path length over the episode's duration, m/s (the mean
//!   over all steps of its speed over each control step);
//! * `lookalikes`: the other actors of the episode whose attribute phrase equals the target's
//!   (for a plain "vehicle" / "pedestrian" instruction: every other actor of the target's type);
//! * `lookalikes_visible_at_start`: those of them with at least one of their nine sample points
//!   in the image and not occluded from the start pose (`visible_fraction > 0`).
//!
//! The tracked-step measures are `null` for an episode without a tracked step, never NaN;
//! aggregation skips nulls. SR and ATF are also reported by speed bin (per target type, edges in
//! [`VEHICLE_SPEED_EDGES`] and [`PEDESTRIAN_SPEED_EDGES`]) and by look-alikes (none / any, in
//! the scene and visible at the start).

use crate::actors::{Actor, TargetType};
use crate::geometry::{CameraModel, Pose4};
use crate::instructions::is_plain;
use crate::protocol::{max_distance, DistanceFloors};
use crate::scene::StaticScene;
use crate::scoring::{aggregate_by, Aggregate, DistanceCategory, EpisodeResult, StepScore};
use crate::visibility::target_visibility;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Speed-bin edges for vehicle targets, m/s; bins are `[lo, hi)`.
///
/// Chosen from the distribution of the target's mean speed over 500-step episodes (the expert,
/// 120 vehicle episodes over the eight towns: 3.0 to 12.9 m/s, quartiles 6.3 / 7.3 / 8.1, 90th
/// percentile 9.1): below 6 (slow streets, long stops at lights and in queues), 6-8 (typical
/// town traffic), 8-10 (free-flowing), 10 and above (the fastest roads, mostly in Town06).
/// Short episodes mostly see the cruise speed of the first seconds and fall in the upper bins.
pub const VEHICLE_SPEED_EDGES: [f64; 3] = [6.0, 8.0, 10.0];
/// Speed-bin edges for pedestrian targets, m/s (120 episodes: 0.9 to 1.7, quartiles 1.17 /
/// 1.33 / 1.45): below 1.2 (children and walkers who pause), 1.2-1.4 (adults' pace), 1.4 and
/// above (brisk walkers, teenagers).
pub const PEDESTRIAN_SPEED_EDGES: [f64; 2] = [1.2, 1.4];

fn speed_edges(target: TargetType) -> &'static [f64] {
    match target {
        TargetType::Vehicle => &VEHICLE_SPEED_EDGES,
        TargetType::Pedestrian => &PEDESTRIAN_SPEED_EDGES,
    }
}

/// The labels of a target type's speed bins, slowest first ("<6", "6-8", "8-10", ">=10").
pub fn speed_bins(target: TargetType) -> Vec<String> {
    let e = speed_edges(target);
    let mut out = vec![format!("<{}", e[0])];
    out.extend(e.windows(2).map(|w| format!("{}-{}", w[0], w[1])));
    out.push(format!(">={}", e[e.len() - 1]));
    out
}

/// The label of the speed bin that `speed` (m/s) falls in.
pub fn speed_bin(target: TargetType, speed: f64) -> String {
    let k = speed_edges(target).iter().filter(|&&e| speed >= e).count();
    speed_bins(target).swap_remove(k)
}

/// Look-alikes of a target in an episode's actors (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Lookalikes {
    pub in_scene: u32,
    pub visible: u32,
}

/// Counts the target's look-alikes among `actors` and those visible from `uav`.
///
/// `phrase` is the instruction's phrase: a plain class name makes every other actor of the
/// target's type a look-alike; otherwise an actor is one if its attribute phrase is the
/// target's.
pub fn count_lookalikes(
    camera: &CameraModel,
    uav: &Pose4,
    scene: &StaticScene,
    actors: &[Actor],
    target: usize,
    phrase: &str,
) -> Lookalikes {
    let t = &actors[target];
    let (kind, own) = (t.attrs.kind.target_type(), t.attrs.phrase());
    let plain = is_plain(phrase);
    let mut out = Lookalikes::default();
    for (j, a) in actors.iter().enumerate() {
        let same = if plain {
            a.attrs.kind.target_type() == kind
        } else {
            a.attrs.phrase() == own
        };
        if j == target || !same {
            continue;
        }
        out.in_scene += 1;
        let v = target_visibility(camera, uav, scene, actors, j);
        out.visible += u32::from(v.visible_fraction > 0.0);
    }
    out
}

/// The per-step accumulation behind an episode's [`Measures`]: one is fed every scored step
/// of a world (the start preview excluded) and read when the episode is reported.
#[derive(Clone, Debug)]
pub struct MeasureAccumulator {
    /// The instruction's own band `[lo, hi]`, metres.
    band: (f32, f32),
    /// Native pixels to policy-frame pixels.
    policy_scale: f32,
    lookalikes: Lookalikes,
    tracked: u32,
    distance_sum: f64,
    in_band: u32,
    px_steps: u32,
    px_height_sum: f64,
    px_width_sum: f64,
    path_m: f64,
    seconds: f64,
}

impl MeasureAccumulator {
    pub fn new(
        target: TargetType,
        distance: DistanceCategory,
        camera: &CameraModel,
        lookalikes: Lookalikes,
    ) -> Self {
        Self {
            band: (
                DistanceFloors::BANDED.get(target, distance),
                max_distance(target, distance),
            ),
            policy_scale: camera.letterbox_scale(),
            lookalikes,
            tracked: 0,
            distance_sum: 0.0,
            in_band: 0,
            px_steps: 0,
            px_height_sum: 0.0,
            px_width_sum: 0.0,
            path_m: 0.0,
            seconds: 0.0,
        }
    }

    /// The instruction's band, metres.
    pub fn band(&self) -> (f32, f32) {
        self.band
    }

    /// Records one scored step: its score, the target's projected box (native pixels), how far
    /// the target moved during the step (metres) and how long the step lasted (seconds).
    pub fn record(
        &mut self,
        score: &StepScore,
        bbox: Option<[f32; 4]>,
        target_moved: f32,
        seconds: f32,
    ) {
        self.path_m += f64::from(target_moved);
        self.seconds += f64::from(seconds);
        if !score.tracked {
            return;
        }
        self.tracked += 1;
        self.distance_sum += f64::from(score.distance);
        let (lo, hi) = self.band;
        self.in_band += u32::from(score.distance >= lo && score.distance <= hi);
        if let Some(b) = bbox {
            self.px_steps += 1;
            self.px_width_sum += f64::from((b[2] - b[0]) * self.policy_scale);
            self.px_height_sum += f64::from((b[3] - b[1]) * self.policy_scale);
        }
    }

    /// The episode's measures so far.
    pub fn measures(&self) -> Measures {
        let per = |sum: f64, n: u32| finite((n > 0).then(|| sum / f64::from(n)));
        Measures {
            mean_tracked_distance: per(self.distance_sum, self.tracked),
            in_band_share: per(f64::from(self.in_band), self.tracked),
            target_px_height: per(self.px_height_sum, self.px_steps),
            target_px_width: per(self.px_width_sum, self.px_steps),
            target_mean_speed: finite((self.seconds > 0.0).then(|| self.path_m / self.seconds)),
            lookalikes: Some(self.lookalikes.in_scene),
            lookalikes_visible_at_start: Some(self.lookalikes.visible),
        }
    }
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// One episode's measures (see the module docs); every field is `null` in results written
/// before the measures existed, and the tracked-step ones are `null` without a tracked step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Measures {
    /// Metres, over tracked steps.
    pub mean_tracked_distance: Option<f64>,
    /// Fraction of tracked steps in the instruction's own band.
    pub in_band_share: Option<f64>,
    /// Policy-frame pixels, over tracked steps.
    pub target_px_height: Option<f64>,
    /// Policy-frame pixels, over tracked steps.
    pub target_px_width: Option<f64>,
    /// m/s, over all steps.
    pub target_mean_speed: Option<f64>,
    pub lookalikes: Option<u32>,
    pub lookalikes_visible_at_start: Option<u32>,
}

/// Means of [`Measures`] over a set of episodes, each over the episodes that have the value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MeanMeasures {
    pub episodes: u32,
    /// Episodes with a tracked step (those the tracked-step means are over).
    pub tracked_episodes: u32,
    pub mean_tracked_distance: Option<f64>,
    pub in_band_share: Option<f64>,
    pub target_px_height: Option<f64>,
    pub target_px_width: Option<f64>,
    pub target_mean_speed: Option<f64>,
    pub lookalikes: Option<f64>,
    pub lookalikes_visible_at_start: Option<f64>,
    /// Share of episodes with at least one look-alike in the scene.
    pub with_lookalikes: Option<f64>,
}

fn mean(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (mut n, mut sum) = (0u32, 0.0);
    for v in values.flatten() {
        n += 1;
        sum += v;
    }
    finite((n > 0).then(|| sum / f64::from(n)))
}

/// The means of the measures of `results`, nulls skipped.
pub fn mean_measures(results: &[&EpisodeResult]) -> MeanMeasures {
    let m = |f: fn(&Measures) -> Option<f64>| mean(results.iter().map(|r| f(&r.measures)));
    MeanMeasures {
        episodes: results.len() as u32,
        tracked_episodes: results
            .iter()
            .filter(|r| r.measures.mean_tracked_distance.is_some())
            .count() as u32,
        mean_tracked_distance: m(|x| x.mean_tracked_distance),
        in_band_share: m(|x| x.in_band_share),
        target_px_height: m(|x| x.target_px_height),
        target_px_width: m(|x| x.target_px_width),
        target_mean_speed: m(|x| x.target_mean_speed),
        lookalikes: m(|x| x.lookalikes.map(f64::from)),
        lookalikes_visible_at_start: m(|x| x.lookalikes_visible_at_start.map(f64::from)),
        with_lookalikes: m(|x| x.lookalikes.map(|n| f64::from(u8::from(n > 0)))),
    }
}

/// The measures' means overall and per (target, distance) cell.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MeasureTable {
    pub overall: MeanMeasures,
    pub by_cell: BTreeMap<String, MeanMeasures>,
}

/// Everything [`slices`] reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Slices {
    pub measures: MeasureTable,
    /// SR / ATF per `"target/bin"` (episodes with a speed only).
    pub by_speed: BTreeMap<String, Aggregate>,
    /// SR / ATF per `"target/none"` and `"target/any"`: look-alikes in the scene.
    pub by_lookalikes: BTreeMap<String, Aggregate>,
    /// Likewise for look-alikes visible at the start.
    pub by_lookalikes_visible: BTreeMap<String, Aggregate>,
    /// The bins of `by_speed` per target type, slowest first.
    pub speed_bins: BTreeMap<String, Vec<String>>,
}

fn any_or_none(n: u32) -> &'static str {
    if n > 0 {
        "any"
    } else {
        "none"
    }
}

/// SR / ATF of `results` per slice key; episodes whose key is `None` are left out.
fn sliced(
    results: &[EpisodeResult],
    key: impl Fn(&EpisodeResult) -> Option<String>,
) -> BTreeMap<String, Aggregate> {
    let kept: Vec<EpisodeResult> = results
        .iter()
        .filter(|r| key(r).is_some())
        .cloned()
        .collect();
    aggregate_by(&kept, |r| key(r).unwrap_or_default())
}

/// The measures' means per cell and SR / ATF by speed bin and by look-alikes.
pub fn slices(results: &[EpisodeResult]) -> Slices {
    let all: Vec<&EpisodeResult> = results.iter().collect();
    let mut cells: BTreeMap<String, Vec<&EpisodeResult>> = BTreeMap::new();
    for r in results {
        let cell = format!("{}/{}", r.target_type.as_str(), r.distance.as_str());
        cells.entry(cell).or_default().push(r);
    }
    let t = |r: &EpisodeResult| r.target_type.as_str();
    Slices {
        measures: MeasureTable {
            overall: mean_measures(&all),
            by_cell: cells
                .into_iter()
                .map(|(k, v)| (k, mean_measures(&v)))
                .collect(),
        },
        by_speed: sliced(results, |r| {
            let s = r.measures.target_mean_speed?;
            Some(format!("{}/{}", t(r), speed_bin(r.target_type, s)))
        }),
        by_lookalikes: sliced(results, |r| {
            Some(format!("{}/{}", t(r), any_or_none(r.measures.lookalikes?)))
        }),
        by_lookalikes_visible: sliced(results, |r| {
            let n = r.measures.lookalikes_visible_at_start?;
            Some(format!("{}/{}", t(r), any_or_none(n)))
        }),
        speed_bins: [TargetType::Vehicle, TargetType::Pedestrian]
            .into_iter()
            .map(|t| (t.as_str().to_string(), speed_bins(t)))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actors::Motion;
    use crate::actors::{sample_pedestrian_attributes, sample_vehicle_attributes, ActorKind};
    use crate::geometry::Vec3;
    use crate::rng::Rng;
    use crate::scoring::Termination;
    use rapier3d::prelude::{RigidBodyBuilder, RigidBodySet};

    fn step(tracked: bool, distance: f32) -> StepScore {
        StepScore {
            valid_control: true,
            in_fov: tracked,
            visible_fraction: if tracked { 1.0 } else { 0.0 },
            distance,
            in_range: true,
            tracked,
            consecutive_misses: 0,
        }
    }

    fn accumulator(target: TargetType, distance: DistanceCategory) -> MeasureAccumulator {
        MeasureAccumulator::new(
            target,
            distance,
            &CameraModel::default(),
            Lookalikes::default(),
        )
    }

    #[test]
    fn band_share_and_mean_distance_of_a_known_sequence() {
        // "At a long distance" for a vehicle: the band is [35, 40] m.
        let mut m = accumulator(TargetType::Vehicle, DistanceCategory::Far);
        assert_eq!(m.band(), (35.0, 40.0));
        for d in [36.0, 38.0, 30.0, 40.0, 20.0, 35.0] {
            m.record(&step(true, d), None, 0.0, 0.2);
        }
        // Untracked steps count for neither, whatever their distance.
        m.record(&step(false, 37.0), None, 0.0, 0.2);
        m.record(&step(false, 10.0), None, 0.0, 0.2);
        let r = m.measures();
        // In band: 36, 38, 40 and 35 (both ends inside); out: 30 and 20.
        assert_eq!(r.in_band_share, Some(4.0 / 6.0));
        assert!((r.mean_tracked_distance.unwrap() - 199.0 / 6.0).abs() < 1e-9);
        // A pedestrian's suitable band is (10, 15]: 10 itself is the close bound, inside too.
        let mut p = accumulator(TargetType::Pedestrian, DistanceCategory::Suitable);
        assert_eq!(p.band(), (10.0, 15.0));
        for d in [9.9, 10.0, 12.0, 15.1] {
            p.record(&step(true, d), None, 0.0, 0.2);
        }
        assert_eq!(p.measures().in_band_share, Some(0.5));
    }

    #[test]
    fn no_tracked_step_gives_nulls_not_nan() {
        let mut m = accumulator(TargetType::Pedestrian, DistanceCategory::Close);
        m.record(&step(false, 5.0), Some([0.0, 0.0, 10.0, 10.0]), 0.3, 0.2);
        let r = m.measures();
        assert_eq!(r.mean_tracked_distance, None);
        assert_eq!(r.in_band_share, None);
        assert_eq!((r.target_px_height, r.target_px_width), (None, None));
        assert!((r.target_mean_speed.unwrap() - 1.5).abs() < 1e-6);
        let json = serde_json::to_string(&r).unwrap();
        assert!(json.contains("\"in_band_share\":null"), "{json}");
        assert!(!json.contains("NaN"));
        // No step at all: no speed either.
        assert_eq!(
            accumulator(TargetType::Vehicle, DistanceCategory::Close)
                .measures()
                .target_mean_speed,
            None
        );
    }

    #[test]
    fn mean_speed_is_path_over_time() {
        let mut m = accumulator(TargetType::Vehicle, DistanceCategory::Close);
        for moved in [2.0, 2.0, 2.0, 0.0] {
            m.record(&step(true, 10.0), None, moved, 0.2);
        }
        // A step cut short by a collision lasts fewer ticks.
        m.record(&step(false, 10.0), None, 0.4, 0.08);
        let v = m.measures().target_mean_speed.unwrap();
        assert!((v - 6.4 / 0.88).abs() < 1e-6, "{v}");
    }

    #[test]
    fn speed_bins_per_target_type() {
        use TargetType::*;
        assert_eq!(speed_bins(Vehicle), ["<6", "6-8", "8-10", ">=10"]);
        assert_eq!(speed_bins(Pedestrian), ["<1.2", "1.2-1.4", ">=1.4"]);
        let v: Vec<String> = [0.0, 5.99, 6.0, 7.9, 8.0, 9.99, 10.0, 30.0]
            .iter()
            .map(|&s| speed_bin(Vehicle, s))
            .collect();
        assert_eq!(
            v,
            ["<6", "<6", "6-8", "6-8", "8-10", "8-10", ">=10", ">=10"]
        );
        assert_eq!(speed_bin(Pedestrian, 1.19), "<1.2");
        assert_eq!(speed_bin(Pedestrian, 1.2), "1.2-1.4");
        assert_eq!(speed_bin(Pedestrian, 1.4), ">=1.4");
    }

    fn actor(kind: ActorKind, x: f32, y: f32, half: Vec3) -> Actor {
        let mut rng = Rng::new(3);
        let mut attrs = if kind == ActorKind::Pedestrian {
            sample_pedestrian_attributes(&mut rng)
        } else {
            sample_vehicle_attributes(&mut rng)
        };
        attrs.kind = kind;
        attrs.color = [220, 20, 20];
        let mut bodies = RigidBodySet::new();
        Actor {
            attrs,
            pose: Pose4::new(x, y, half.z, 0.0),
            velocity: Vec3::ZERO,
            half,
            motion: Motion::Parked,
            body: bodies.insert(RigidBodyBuilder::kinematic_position_based().build()),
        }
    }

    fn open_ground() -> StaticScene {
        StaticScene::build(&[], &[], [-300.0, -300.0, 300.0, 300.0])
    }

    #[test]
    fn pixel_size_of_a_known_pose_is_focal_times_size_over_distance() {
        // A level camera 20 m behind a 0.2 x 0.5 x 1.8 m box, at the box's centre height.
        let camera = CameraModel {
            pitch_deg: 0.0,
            ..CameraModel::default()
        };
        let half = Vec3::new(0.1, 0.25, 0.9);
        let t = actor(ActorKind::Pedestrian, 20.0, 0.0, half);
        let uav = Pose4::new(0.0, 0.0, 0.9 + 0.5, 0.0);
        let bbox = crate::visibility::projected_bbox(&camera, &uav, &t).unwrap();
        let mut m = MeasureAccumulator::new(
            TargetType::Pedestrian,
            DistanceCategory::Far,
            &camera,
            Lookalikes::default(),
        );
        m.record(&step(true, 20.0), Some(bbox), 0.0, 0.2);
        m.record(&step(true, 20.0), Some(bbox), 0.0, 0.2);
        let r = m.measures();
        // focal 165.685 native px, 224 / 800 to the policy frame.
        let f = camera.focal() * 224.0 / 800.0;
        let (h, w) = (f * 1.8 / 20.0, f * 0.5 / 20.0);
        assert!((f64::from(h) - r.target_px_height.unwrap()).abs() < 0.01 * f64::from(h));
        assert!((f64::from(w) - r.target_px_width.unwrap()).abs() < 0.01 * f64::from(w));
        // About 4.2 x 1.2 px: a pedestrian at 20 m is a few pixels of the policy frame.
        assert!((r.target_px_height.unwrap() - 4.17).abs() < 0.05);
    }

    #[test]
    fn lookalikes_count_the_same_phrase_and_what_the_start_pose_sees() {
        let car = Vec3::new(2.2, 0.9, 0.75);
        let mut actors = vec![
            actor(ActorKind::Car, 15.0, 0.0, car),  // the target, a red car
            actor(ActorKind::Car, 25.0, 6.0, car),  // red, ahead: visible
            actor(ActorKind::Car, -20.0, 0.0, car), // red, behind the camera
            actor(ActorKind::Car, 25.0, -6.0, car), // blue, ahead
            actor(ActorKind::Bicycle, 20.0, 3.0, Vec3::new(0.9, 0.3, 0.875)), // red bicycle
            actor(ActorKind::Pedestrian, 18.0, -3.0, Vec3::new(0.2, 0.3, 0.9)),
        ];
        actors[3].attrs.color = [30, 60, 200];
        assert_eq!(actors[0].attrs.phrase(), "red vehicle");
        assert_eq!(actors[4].attrs.phrase(), "red bicycle");
        let cam = CameraModel::default();
        let uav = Pose4::new(0.0, 0.0, 3.0, 0.0);
        let scene = open_ground();
        let n = count_lookalikes(&cam, &uav, &scene, &actors, 0, "red vehicle");
        assert_eq!(
            n,
            Lookalikes {
                in_scene: 2,
                visible: 1
            }
        );
        // A plain "vehicle" makes every other vehicle one: the three cars and the bicycle.
        let n = count_lookalikes(&cam, &uav, &scene, &actors, 0, "vehicle");
        assert_eq!(
            n,
            Lookalikes {
                in_scene: 4,
                visible: 3
            }
        );
        // Hidden behind a wall, the red car ahead is no longer visible at the start.
        let wall = crate::town::Building {
            center: [21.0, 6.0, 5.0],
            half: [0.5, 4.0, 5.0],
            color: [0, 0, 0],
        };
        let walled = StaticScene::build(&[wall], &[], [-300.0, -300.0, 300.0, 300.0]);
        let n = count_lookalikes(&cam, &uav, &walled, &actors, 0, "red vehicle");
        assert_eq!(
            n,
            Lookalikes {
                in_scene: 2,
                visible: 0
            }
        );
    }

    fn result(target_type: TargetType, success: bool, measures: Measures) -> EpisodeResult {
        EpisodeResult {
            town: "Town02".into(),
            seed: 0,
            target_type,
            distance: DistanceCategory::Far,
            instruction: String::new(),
            steps: 500,
            tracked_steps: if success { 500 } else { 0 },
            success,
            termination: if success {
                Termination::Success
            } else {
                Termination::Lost
            },
            collision: false,
            contact_steps: 0,
            invalid_controls: 0,
            measures,
        }
    }

    #[test]
    fn slices_skip_nulls_and_split_by_speed_and_lookalikes() {
        let m = |d: Option<f64>, speed: f64, look: u32, vis: u32| Measures {
            mean_tracked_distance: d,
            in_band_share: d.map(|_| 0.5),
            target_px_height: d.map(|_| 4.0),
            target_px_width: d.map(|_| 2.0),
            target_mean_speed: Some(speed),
            lookalikes: Some(look),
            lookalikes_visible_at_start: Some(vis),
        };
        let rs = vec![
            result(TargetType::Vehicle, true, m(Some(30.0), 10.0, 0, 0)),
            result(TargetType::Vehicle, true, m(Some(36.0), 2.0, 2, 1)),
            result(TargetType::Vehicle, false, m(None, 12.0, 1, 0)),
            result(TargetType::Pedestrian, true, m(Some(12.0), 1.3, 0, 0)),
            // Written before the measures: every field null.
            result(TargetType::Pedestrian, false, Measures::default()),
        ];
        let s = slices(&rs);
        let veh = &s.measures.by_cell["vehicle/far"];
        assert_eq!((veh.episodes, veh.tracked_episodes), (3, 2));
        assert_eq!(veh.mean_tracked_distance, Some(33.0));
        assert_eq!(veh.target_mean_speed, Some(8.0));
        assert_eq!(veh.lookalikes, Some(1.0));
        assert!((veh.with_lookalikes.unwrap() - 2.0 / 3.0).abs() < 1e-12);
        let ped = &s.measures.by_cell["pedestrian/far"];
        assert_eq!((ped.episodes, ped.lookalikes), (2, Some(0.0)));
        assert_eq!(s.measures.overall.episodes, 5);
        let keys: Vec<&str> = s.by_speed.keys().map(String::as_str).collect();
        assert_eq!(keys, ["pedestrian/1.2-1.4", "vehicle/<6", "vehicle/>=10"]);
        let fast = &s.by_speed["vehicle/>=10"];
        assert_eq!((fast.episodes, fast.sr), (2, 0.5));
        assert_eq!(s.by_lookalikes["vehicle/any"].episodes, 2);
        assert_eq!(s.by_lookalikes["vehicle/none"].sr, 1.0);
        assert_eq!(s.by_lookalikes["pedestrian/none"].episodes, 1);
        assert_eq!(s.by_lookalikes_visible["vehicle/none"].episodes, 2);
        assert_eq!(s.by_lookalikes_visible["vehicle/any"].successes, 1);
        let json = serde_json::to_string(&s).unwrap();
        assert!(
            !json.contains("NaN") && json.contains("\"speed_bins\""),
            "{json}"
        );
    }

    #[test]
    fn old_results_load_with_null_measures() {
        let old = r#"{"town":"Town02","seed":1,"target_type":"vehicle","distance":"close",
            "instruction":"","steps":3,"tracked_steps":2,"success":false,"termination":"lost",
            "collision":false,"invalid_controls":0,"key":"seen/00001"}"#;
        let r: EpisodeResult = serde_json::from_str(old).unwrap();
        assert_eq!(r.measures, Measures::default());
        let back = serde_json::to_string(&r).unwrap();
        assert!(back.contains("\"lookalikes\":null"), "{back}");
    }
}
