//! Episode specs (town, seed, target, distance category, instruction, initial pose, weather) and
//! the sampler that draws them.
//!
//! # Reading of the initial-pose table
//! The paper's table "Spatial Configurations for Automated Data Collection" gives X / Y / Z
//! ranges in metres behind, beside and above the target, and a yaw perturbation that places the
//! UAV rear, right-rear or left-rear. How the ranges are measured is the protocol's
//! [`StartReading`]: by default in plain metres from the target's bounding box (X behind its
//! rear face, Y from its centre line, Z above its top), so that no "Near" start lies inside a
//! car; the earlier reading took units of 3.9 m about the centre. The (X, Y) offset is then
//! turned about the target by the sampled yaw, and the UAV faces the target.

use crate::actors::{Actor, Actors, TargetType};
use crate::error::{invalid, CoreError, Result};
use crate::geometry::{CameraModel, Pose4, Vec3};
use crate::protocol::{start_row, Distractors, Protocol, StartOrigin, StartReading, UAV_RADIUS_M};
use crate::rng::Rng;
use crate::scoring::DistanceCategory;
use crate::town::Town;
use crate::visibility::target_visibility;
use serde::{Deserialize, Serialize};

/// Version 2: the spec carries its [`Protocol`] (it replaced `scoring` and `lookalike_keep`).
pub const SPEC_VERSION: u32 = 2;
pub use crate::protocol::WEATHER_RANGES;

/// Domain randomisation, as `carla.WeatherParameters` (the paper's ranges).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Weather {
    pub cloudiness: f32,
    pub precipitation: f32,
    pub precipitation_deposits: f32,
    pub wind_intensity: f32,
    pub fog_density: f32,
    pub fog_distance: f32,
    pub wetness: f32,
    pub sun_azimuth_angle: f32,
    pub sun_altitude_angle: f32,
}

impl Weather {
    pub fn values(&self) -> [f32; 9] {
        [
            self.cloudiness,
            self.precipitation,
            self.precipitation_deposits,
            self.wind_intensity,
            self.fog_density,
            self.fog_distance,
            self.wetness,
            self.sun_azimuth_angle,
            self.sun_altitude_angle,
        ]
    }

    pub fn sample(rng: &mut Rng) -> Self {
        let v: Vec<f32> = WEATHER_RANGES
            .iter()
            .map(|(_, lo, hi)| rng.range(*lo, *hi))
            .collect();
        Self {
            cloudiness: v[0],
            precipitation: v[1],
            precipitation_deposits: v[2],
            wind_intensity: v[3],
            fog_density: v[4],
            fog_distance: v[5],
            wetness: v[6],
            sun_azimuth_angle: v[7],
            sun_altitude_angle: v[8],
        }
    }

    pub fn validate(&self) -> Result<()> {
        for ((name, lo, hi), v) in WEATHER_RANGES.iter().zip(self.values()) {
            if !(v.is_finite() && v >= *lo && v <= *hi) {
                return Err(invalid(
                    &format!("weather.{name}"),
                    v,
                    &format!("a value in [{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for Weather {
    fn default() -> Self {
        Self {
            cloudiness: 10.0,
            precipitation: 0.0,
            precipitation_deposits: 0.0,
            wind_intensity: 0.0,
            fog_density: 0.0,
            fog_distance: 150.0,
            wetness: 0.0,
            sun_azimuth_angle: 135.0,
            sun_altitude_angle: 45.0,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartSide {
    Rear,
    RightRear,
    LeftRear,
}

/// The sampled start offset, in table units (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitialOffset {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub side: StartSide,
    pub yaw_deg: f32,
}

impl InitialOffset {
    pub fn sample(target: TargetType, distance: DistanceCategory, rng: &mut Rng) -> Self {
        let row = start_row(target, distance);
        let side_idx = rng.below(3);
        let side = [StartSide::Rear, StartSide::RightRear, StartSide::LeftRear][side_idx];
        let (ylo, yhi) = row.yaw[side_idx];
        Self {
            x: rng.range(row.x.0, row.x.1),
            y: rng.range(row.y.0, row.y.1),
            z: rng.range(row.z.0, row.z.1),
            side,
            yaw_deg: rng.range(ylo, yhi),
        }
    }

    /// The offset from the target's centre in metres, in a frame whose x is the target's
    /// heading, for a target of half extents `half` read as `reading` says.
    pub fn metres_in_target_frame(&self, reading: &StartReading, half: Vec3) -> Vec3 {
        let k = reading.scale;
        let (x, y, z) = match reading.origin {
            StartOrigin::Centre => (self.x * k, self.y * k, self.z * k),
            // Behind the rear face (x <= 0 in the table), above the top.
            StartOrigin::Box => (self.x * k - half.x, self.y * k, self.z * k + half.z),
        };
        // The table's yaw is CARLA's (clockwise from above, y to the right): its negative
        // "right-rear" range turns the rear offset to the right, which is -yaw in our
        // right-handed frame (y to the left).
        let (s, c) = (-self.yaw_deg).to_radians().sin_cos();
        Vec3::new(c * x - s * y, s * x + c * y, z)
    }

    /// The anchor pose for `target` where it is now: the offset point, facing its centre.
    pub fn anchor(&self, reading: &StartReading, target: &Actor) -> Pose4 {
        let o = self.metres_in_target_frame(reading, target.half);
        let centre = target.pose.position();
        let frame = Pose4::new(centre.x, centre.y, centre.z, target.pose.yaw);
        let p = frame.body_to_world(o);
        let yaw = (centre.y - p.y).atan2(centre.x - p.x);
        Pose4::new(p.x, p.y, p.z, yaw)
    }

    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("x", self.x),
            ("y", self.y),
            ("z", self.z),
            ("yaw_deg", self.yaw_deg),
        ] {
            if !v.is_finite() {
                return Err(invalid(&format!("offset.{name}"), v, "a finite number"));
            }
        }
        Ok(())
    }
}

/// Everything that defines an episode; serialisable to and from JSON.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSpec {
    pub version: u32,
    pub town: String,
    pub seed: u64,
    pub target_type: TargetType,
    pub distance: DistanceCategory,
    /// Index of the target among the episode's actors (vehicles first, then pedestrians).
    pub target: usize,
    pub phrase: String,
    pub instruction: String,
    pub offset: InitialOffset,
    pub weather: Weather,
    /// How the episode was drawn and is scored.
    pub protocol: Protocol,
}

/// The base instruction template of the paper.
pub fn base_instruction(phrase: &str, distance: DistanceCategory) -> String {
    format!(
        "Track the {phrase} at a {} distance.",
        distance.instruction_word()
    )
}

/// The actors of an episode as the world builds them (spawn, then the protocol's distractor pass).
pub fn episode_actors(town: &Town, seed: u64, target: usize, protocol: &Protocol) -> Actors {
    with_distractors(
        Actors::spawn(town, &mut Rng::stream(seed, "actors")),
        seed,
        target,
        protocol,
    )
}

/// The distractor pass of [`episode_actors`] on already spawned actors: look-alike suppression
/// under [`Distractors::Distinct`], nothing under [`Distractors::Random`].
fn with_distractors(mut actors: Actors, seed: u64, target: usize, protocol: &Protocol) -> Actors {
    if protocol.distractors == Distractors::Distinct {
        let mut rng = Rng::stream(seed, "lookalikes");
        actors.make_target_distinct(target, protocol.lookalike_keep, &mut rng);
    }
    actors
}

/// Whether a start pose is valid: free space around the UAV, above the minimum altitude,
/// within the category's upper bound, target centre in view and at least half of it visible.
pub fn start_is_valid(
    town: &Town,
    actors: &Actors,
    target: usize,
    pose: &Pose4,
    d_max: f32,
    min_altitude: f32,
) -> bool {
    let p = pose.position();
    let t = &actors.list[target];
    if p.z < min_altitude || (p - t.pose.position()).length() > d_max {
        return false;
    }
    let clearance = UAV_RADIUS_M + 0.5;
    if town.scene.ball_overlaps(p, clearance)
        || actors.list.iter().any(|a| a.contains(p, clearance))
    {
        return false;
    }
    let vis = target_visibility(
        &CameraModel::default(),
        pose,
        &town.scene,
        &actors.list,
        target,
    );
    vis.in_fov && vis.visible_fraction >= 0.5
}

impl EpisodeSpec {
    /// Draws an episode in `town` for a target type and distance category (deterministic in `seed`).
    pub fn sample(
        town_name: &str,
        seed: u64,
        target_type: TargetType,
        distance: DistanceCategory,
        protocol: &Protocol,
    ) -> Result<Self> {
        Self::sample_for(town_name, seed, target_type, distance, protocol, None)
    }

    /// [`Self::sample`], optionally for a given phrase: the target is then an actor of the
    /// episode with that attribute phrase (any actor of the type for a plain class name), and
    /// the instruction uses it. Episodes without such an actor are a sampling error.
    pub fn sample_for(
        town_name: &str,
        seed: u64,
        target_type: TargetType,
        distance: DistanceCategory,
        protocol: &Protocol,
        phrase: Option<&str>,
    ) -> Result<Self> {
        protocol.validate()?;
        if let Some(p) = phrase {
            let known = crate::instructions::seen_phrases(target_type);
            if !known.iter().any(|k| k == p) {
                return Err(invalid(
                    "phrase",
                    format!("{p:?}"),
                    &format!(
                        "a seen {} phrase ({})",
                        target_type.as_str(),
                        known.join(", ")
                    ),
                ));
            }
        }
        let town = Town::get(town_name, protocol.roads)?;
        let mut rng = Rng::stream(seed, "sampler");
        let base = Actors::spawn(&town, &mut Rng::stream(seed, "actors"));
        let wanted = |i: usize| match phrase {
            Some(p) if !crate::instructions::is_plain(p) => base.list[i].attrs.phrase() == p,
            _ => true,
        };
        let mut candidates: Vec<usize> = (0..base.list.len())
            .filter(|&i| base.list[i].attrs.kind.target_type() == target_type && wanted(i))
            .collect();
        if candidates.is_empty() {
            return Err(CoreError::Sampling {
                what: format!("{town_name} seed {seed} {}", phrase.unwrap_or("")),
                why: "no actor of the episode has that phrase".into(),
            });
        }
        // Shuffle; with look-alike suppression, prefer targets whose phrase nobody else shares.
        for i in (1..candidates.len()).rev() {
            candidates.swap(i, rng.below(i + 1));
        }
        if protocol.distractors == Distractors::Distinct {
            let phrase_count = |i: usize| {
                base.list
                    .iter()
                    .filter(|a| a.attrs.phrase() == base.list[i].attrs.phrase())
                    .count()
            };
            candidates.sort_by_key(|&i| phrase_count(i) > 1);
        }
        let d_max = distance.max_distance(target_type);
        // The draw is always made so that the random stream does not depend on the distance;
        // plain class names are never paired with the close distance (see `instructions`).
        let generic = rng.chance(protocol.generic_phrase)
            && crate::instructions::pairs_with(target_type.as_str(), distance);
        for &target in candidates.iter().take(12) {
            // The spawn is the same for every candidate: reuse it rather than spawn again.
            let actors = with_distractors(base.clone(), seed, target, protocol);
            let t = &actors.list[target];
            for _ in 0..30 {
                let offset = InitialOffset::sample(target_type, distance, &mut rng);
                let pose = offset.anchor(&protocol.start, t);
                if !start_is_valid(&town, &actors, target, &pose, d_max, protocol.min_altitude) {
                    continue;
                }
                let phrase = match phrase {
                    Some(p) => p.to_string(),
                    None if generic => t.attrs.generic_phrase().to_string(),
                    None => t.attrs.phrase(),
                };
                return Ok(Self {
                    version: SPEC_VERSION,
                    town: town_name.to_string(),
                    seed,
                    target_type,
                    distance,
                    target,
                    instruction: base_instruction(&phrase, distance),
                    phrase,
                    offset,
                    weather: Weather::sample(&mut Rng::stream(seed, "weather")),
                    protocol: *protocol,
                });
            }
        }
        Err(CoreError::Sampling {
            what: format!(
                "{town_name} seed {seed} {} {}",
                target_type.as_str(),
                distance.as_str()
            ),
            why: "no target with a free, visible start pose in 12 candidates x 30 offsets".into(),
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn from_json(s: &str) -> Result<Self> {
        let spec: Self = serde_json::from_str(s).map_err(|e| CoreError::Spec(e.to_string()))?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks every field that JSON alone cannot: the town, the target, ranges.
    pub fn validate(&self) -> Result<()> {
        if self.version != SPEC_VERSION {
            return Err(invalid("version", self.version, &format!("{SPEC_VERSION}")));
        }
        crate::town::town_style(&self.town)?;
        self.offset.validate()?;
        self.weather.validate()?;
        self.protocol.validate()?;
        let n = crate::actors::N_VEHICLES + crate::actors::N_PEDESTRIANS;
        if self.target >= n {
            return Err(invalid(
                "target",
                self.target,
                &format!("an actor index in [0, {n})"),
            ));
        }
        let is_ped = self.target >= crate::actors::N_VEHICLES;
        if is_ped != (self.target_type == TargetType::Pedestrian) {
            let want = if is_ped { "pedestrian" } else { "vehicle" };
            return Err(invalid(
                "target_type",
                self.target_type.as_str(),
                &format!("{want} (actor {} is a {want})", self.target),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::ALL_TOWNS;

    /// Every corner of every row, under both readings, for a 4.6 m car and a 1.8 m person:
    /// inside its category, above the target, and outside the target's box.
    #[test]
    fn every_table_corner_is_inside_its_category() {
        let halves = [
            (TargetType::Vehicle, Vec3::new(2.3, 0.9, 0.75)),
            (TargetType::Pedestrian, Vec3::new(0.25, 0.25, 0.9)),
        ];
        for reading in [StartReading::METRES_FROM_BOX, StartReading::LEGACY] {
            for (tt, half) in halves {
                for d in DistanceCategory::ALL {
                    let row = start_row(tt, d);
                    for x in [row.x.0, row.x.1] {
                        for y in [row.y.0, row.y.1] {
                            for z in [row.z.0, row.z.1] {
                                let o = InitialOffset {
                                    x,
                                    y,
                                    z,
                                    side: StartSide::Rear,
                                    yaw_deg: 0.0,
                                };
                                let m = o.metres_in_target_frame(&reading, half);
                                let r = m.length();
                                assert!(r <= d.max_distance(tt), "{tt:?} {d:?} corner at {r} m");
                                assert!(m.z > 0.0);
                                assert!(m.x < -half.x, "{tt:?} {d:?} {reading:?} inside: {m:?}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn sampled_starts_are_valid_in_every_town() {
        let opts = Protocol::default();
        for (k, town) in ALL_TOWNS.iter().enumerate() {
            for tt in [TargetType::Vehicle, TargetType::Pedestrian] {
                for d in DistanceCategory::ALL {
                    let seed = 100 + k as u64;
                    let spec = EpisodeSpec::sample(town, seed, tt, d, &opts).unwrap();
                    let t = Town::get(town, opts.roads).unwrap();
                    let actors = episode_actors(&t, seed, spec.target, &spec.protocol);
                    let target = &actors.list[spec.target];
                    assert_eq!(target.attrs.kind.target_type(), tt);
                    let pose = spec.offset.anchor(&spec.protocol.start, target);
                    assert!(start_is_valid(
                        &t,
                        &actors,
                        spec.target,
                        &pose,
                        d.max_distance(tt),
                        spec.protocol.min_altitude
                    ));
                    assert!(spec.instruction.starts_with("Track the "));
                }
            }
        }
    }

    #[test]
    fn right_rear_starts_are_on_the_targets_right() {
        let half = Vec3::new(2.3, 0.9, 0.75);
        for (yaw_deg, side) in [(-40.0, StartSide::RightRear), (40.0, StartSide::LeftRear)] {
            let o = InitialOffset {
                x: -3.0,
                y: 0.0,
                z: 1.0,
                side,
                yaw_deg,
            };
            let m = o.metres_in_target_frame(&StartReading::METRES_FROM_BOX, half);
            // Our frame: x ahead of the target, y to its left.
            assert!(m.x < 0.0);
            assert_eq!(m.y < 0.0, side == StartSide::RightRear, "{side:?} at {m:?}");
        }
    }

    #[test]
    fn spec_json_round_trip_and_validation() {
        let spec = EpisodeSpec::sample(
            "Town02",
            7,
            TargetType::Pedestrian,
            DistanceCategory::Far,
            &Protocol::default(),
        )
        .unwrap();
        let back = EpisodeSpec::from_json(&spec.to_json()).unwrap();
        assert_eq!(spec, back);
        let again = EpisodeSpec::sample(
            "Town02",
            7,
            TargetType::Pedestrian,
            DistanceCategory::Far,
            &Protocol::default(),
        )
        .unwrap();
        assert_eq!(spec, again);
        let mut bad = spec.clone();
        bad.town = "Nowhere".into();
        assert!(matches!(bad.validate(), Err(CoreError::UnknownTown { .. })));
        let mut bad = spec.clone();
        bad.weather.fog_density = 99.0;
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("fog_density"));
        let mut bad = spec;
        bad.target = 3;
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("target_type"));
        assert!(EpisodeSpec::from_json("{").is_err());
    }

    #[test]
    fn weather_in_the_papers_ranges() {
        // The paper's ranges typed out here (appendix "Domain Randomization"), not read from
        // WEATHER_RANGES, so a wrong table fails instead of validating against itself.
        let paper: [(&str, f32, f32); 9] = [
            ("cloudiness", 0.0, 35.0),
            ("precipitation", 0.0, 40.0),
            ("precipitation_deposits", 0.0, 30.0),
            ("wind_intensity", 0.0, 10.0),
            ("fog_density", 0.0, 30.0),
            ("fog_distance", 100.0, 200.0),
            ("wetness", 0.0, 10.0),
            ("sun_azimuth_angle", 0.0, 360.0),
            ("sun_altitude_angle", -5.0, 90.0),
        ];
        const N: usize = 400;
        const BINS: usize = 5;
        let mut rng = Rng::new(5);
        let mut counts = [[0usize; BINS]; 9];
        for _ in 0..N {
            let w = Weather::sample(&mut rng);
            w.validate().unwrap();
            for (k, ((name, lo, hi), v)) in paper.iter().zip(w.values()).enumerate() {
                assert!(
                    (*lo..=*hi).contains(&v),
                    "{name} = {v} outside [{lo}, {hi}]"
                );
                let bin = (((v - lo) / (hi - lo)) * BINS as f32) as usize;
                counts[k][bin.min(BINS - 1)] += 1;
            }
        }
        // Spread over the whole range: each fifth holds a fair share of the uniform draws
        // (80 expected; 40 is over 4 standard deviations below).
        for ((name, _, _), c) in paper.iter().zip(&counts) {
            assert!(c.iter().all(|&n| n >= N / BINS / 2), "{name} bins {c:?}");
        }
    }
}
