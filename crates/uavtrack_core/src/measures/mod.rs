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
mod tests;
