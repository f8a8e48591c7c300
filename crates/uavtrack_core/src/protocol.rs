//! The benchmark's protocol: every constant of the paper, named once and cited, and the
//! [`Protocol`]: the readings of the paper that change scores, recorded in every episode spec.
//!
//! Citations name the paper's sections and tables ("UAV-Track VLA: Embodied Aerial Tracking via
//! Vision-Language-Action Models"); "ours" marks a value the paper does not give.
//! `docs/PROTOCOL.md` sets each rule beside the paper's own words.

use crate::actors::TargetType;
use crate::error::{invalid, Result};
use crate::scoring::DistanceCategory;
use crate::town::RoadSource;
use serde::{Deserialize, Serialize};

// ---------------------------------------------------------------------------------------------
// Camera: appendix "Simulation Environment", sensor configuration.
/// Native camera width in pixels.
pub const CAMERA_WIDTH: usize = 800;
/// Native camera height in pixels.
pub const CAMERA_HEIGHT: usize = 600;
/// Horizontal field of view in degrees.
pub const CAMERA_HFOV_DEG: f32 = 135.0;
/// The camera is mounted this far below the UAV's centre of mass (z = -0.5 m).
pub const CAMERA_MOUNT_BELOW_M: f32 = 0.5;
/// Camera pitch in degrees (yaw and roll are 0).
pub const CAMERA_PITCH_DEG: f32 = -15.0;

// Policy input and output: "Problem Formulation" and appendix "Visual Pre-processing".
/// Side of the square policy frame: 800x600 scaled by the larger side to 224x168, zero-padded.
pub const POLICY_FRAME: usize = 224;
/// Frames the policy sees: t-3 .. t, black before t = 3 ("Visual Observations").
pub const HISTORY_FRAMES: usize = 4;
/// Steps of an action chunk, `k = 25` ("Future Action Trajectory").
pub const CHUNK_LEN: usize = 25;
/// `[dx, dy, dz, dyaw]` per action.
pub const ACTION_DIM: usize = 4;
/// `S_t = [vx, vy, vz, yaw_rate]` ("Proprioceptive State").
pub const STATE_DIM: usize = 4;
/// `P_t = [dx, dy, dz, dyaw]` of the target (the auxiliary grounding head's output).
pub const TARGET_POSE_DIM: usize = 4;

// Rates: appendix "Simulation Environment", asynchronous sampling: "Visual observations are
// captured at 5 Hz", "proprioceptive states and action chunking sequences are recorded at
// 25 Hz". How many actions of a chunk run per query in evaluation is ours.
/// Control ticks per second.
pub const CONTROL_HZ: f32 = 25.0;
/// Control ticks executed per observation: 5 at 25 Hz is a 5 Hz policy (ours).
pub const TICKS_PER_STEP: usize = 5;

// UAV motion limits: appendix "Expert Demonstrations", control granularity.
/// Horizontal step per tick (the vehicles' human step size), metres.
pub const MAX_HORIZONTAL_STEP_M: f32 = 1.35;
/// Horizontal step per tick of the human demonstrations for pedestrians, metres.
pub const PEDESTRIAN_HORIZONTAL_STEP_M: f32 = 0.1;
/// Vertical step per tick, metres.
pub const MAX_VERTICAL_STEP_M: f32 = 0.35;
/// Yaw step per tick, degrees.
pub const MAX_YAW_STEP_DEG: f32 = 3.5;
/// The APF's anti-ground force keeps at least this altitude (appendix "Automated Collection").
pub const PAPER_APF_MIN_ALTITUDE_M: f32 = 0.1;
/// Our flight controller's floor for the UAV centre (ours: the camera hangs 0.5 m below it, so
/// the paper's 0.1 m would put the camera under the road).
pub const MIN_ALTITUDE_M: f32 = 0.8;
/// Radius of the UAV's collision ball (ours).
pub const UAV_RADIUS_M: f32 = 0.25;

// Scoring: "Evaluation Metrics" and appendix "Evaluation Metrics".
/// Upper distance bounds of vehicles, close / suitable / long, metres ("<= 25 m, 35 m, 40 m").
pub const VEHICLE_MAX_DISTANCE_M: [f32; 3] = [25.0, 35.0, 40.0];
/// Upper distance bounds of pedestrians, close / suitable / long ("<= 10 m, 15 m, 20 m").
pub const PEDESTRIAN_MAX_DISTANCE_M: [f32; 3] = [10.0, 15.0, 20.0];
/// Consecutive untracked steps that make a fatal failure (tolerance threshold tau).
pub const TOLERANCE_STEPS: u32 = 15;
/// Steps of a successful episode (appendix and "Experimental Setup": 500 steps).
pub const HORIZON_STEPS: u32 = 500;
/// The main text's "Evaluation Metrics" says a 200-step episode; kept as an option.
pub const MAIN_TEXT_HORIZON_STEPS: u32 = 200;

// Start poses: appendix table "Spatial Configurations for Automated Data Collection".
/// One row: X (behind, negative), Y (left), Z (above) ranges in metres and the yaw perturbation
/// ranges in degrees for the rear, right-rear and left-rear starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartRow {
    pub x: (f32, f32),
    pub y: (f32, f32),
    pub z: (f32, f32),
    pub yaw: [(f32, f32); 3],
}

const VEHICLE_YAW: [(f32, f32); 3] = [(-10.0, 10.0), (-60.0, -10.0), (10.0, 60.0)];
const PEDESTRIAN_YAW: [(f32, f32); 3] = [(-8.0, 8.0), (-50.0, -8.0), (8.0, 50.0)];
/// The table's rows (Near / Close / Far are our close / suitable / far), vehicles.
pub const VEHICLE_START_TABLE: [StartRow; 3] = [
    StartRow {
        x: (-2.5, -1.75),
        y: (-3.0, 3.0),
        z: (0.2, 1.5),
        yaw: VEHICLE_YAW,
    },
    StartRow {
        x: (-4.0, -1.0),
        y: (-2.0, 2.0),
        z: (0.3, 2.5),
        yaw: VEHICLE_YAW,
    },
    StartRow {
        x: (-8.0, -2.0),
        y: (-1.5, 1.5),
        z: (0.6, 5.0),
        yaw: VEHICLE_YAW,
    },
];
/// The table's rows for pedestrians.
pub const PEDESTRIAN_START_TABLE: [StartRow; 3] = [
    StartRow {
        x: (-1.5, -0.5),
        y: (-0.5, 0.5),
        z: (0.1, 0.7),
        yaw: PEDESTRIAN_YAW,
    },
    StartRow {
        x: (-2.0, -0.8),
        y: (-1.0, 1.0),
        z: (0.2, 1.5),
        yaw: PEDESTRIAN_YAW,
    },
    StartRow {
        x: (-4.0, -1.6),
        y: (-0.8, 0.8),
        z: (0.4, 3.0),
        yaw: PEDESTRIAN_YAW,
    },
];
/// The earlier reading of the table: units of 3.9 m about the target's centre (ours; every
/// corner of every row then lies inside its distance category).
pub const LEGACY_START_SCALE: f32 = 3.9;

// Domain randomisation: appendix "Domain Randomization" (`carla.WeatherParameters`).
/// (name, lo, hi) of each weather parameter, sampled uniformly.
pub const WEATHER_RANGES: [(&str, f32, f32); 9] = [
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
/// Vehicles (two-wheelers included) spawned per episode.
pub const N_VEHICLES: usize = 30;
/// Pedestrians spawned per episode.
pub const N_PEDESTRIANS: usize = 20;

// The automated pipeline's APF: appendix "Automated Data Collection".
/// Cap of the repulsive force.
pub const APF_MAX_REPULSION: f32 = 1.5;
/// Safety margin around pedestrians, metres.
pub const APF_MARGIN_PEDESTRIAN_M: f32 = 0.35;
/// Safety margin around vehicles, metres.
pub const APF_MARGIN_VEHICLE_M: f32 = 0.5;
/// Safety margin around everything else, metres.
pub const APF_MARGIN_STATIC_M: f32 = 0.15;
/// Regression coefficient toward the anchor pose under continuous perturbation.
pub const PERTURBATION_REGRESSION: f32 = 0.6;

// Instructions: appendix "Instruction Generation" and the zero-shot table.
/// All instructions.
pub const N_PROMPTS: usize = 176;
/// Seen (training) instructions.
pub const N_SEEN_PROMPTS: usize = 136;
/// Zero-shot instructions (the appendix table, verbatim).
pub const N_ZERO_SHOT_PROMPTS: usize = 40;
/// The zero-shot table's single-variable substitution groups ("Verb Changed", "Object
/// Changed", "Distance Changed"); the prompt-sensitivity table normalises across them.
pub const SUBSTITUTION_GROUPS: [&str; 3] = ["verb", "object", "distance"];

// Efficiency: "Inference Efficiency Comparison".
/// UAV-Track VLA's mean single-step inference latency, seconds.
pub const PAPER_LATENCY_S: f64 = 0.0571;
/// The paper's timing sample ("approximately 1,200 valid data points per model").
pub const PAPER_LATENCY_SAMPLES: usize = 1200;

// ---------------------------------------------------------------------------------------------

/// The paper's upper distance bound of a category, metres.
pub fn max_distance(target: TargetType, distance: DistanceCategory) -> f32 {
    let row = match target {
        TargetType::Vehicle => VEHICLE_MAX_DISTANCE_M,
        TargetType::Pedestrian => PEDESTRIAN_MAX_DISTANCE_M,
    };
    row[distance.index()]
}

/// The start table's row for a target type and distance category.
pub fn start_row(target: TargetType, distance: DistanceCategory) -> StartRow {
    match target {
        TargetType::Vehicle => VEHICLE_START_TABLE[distance.index()],
        TargetType::Pedestrian => PEDESTRIAN_START_TABLE[distance.index()],
    }
}

/// When a step counts as in the field of view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FovRule {
    /// The target's centre projects inside the image.
    Centre,
    /// The target's whole projected bounding box lies inside the image (the paper's words).
    Box,
}

/// Where the start table's offsets are measured from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartOrigin {
    /// X behind the box's rear face, Y from the centre line, Z above the box's top.
    Box,
    /// X, Y, Z from the box's centre.
    Centre,
}

/// How the start table is read.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartReading {
    /// Metres per table unit.
    pub scale: f32,
    pub origin: StartOrigin,
}

impl StartReading {
    /// The table in plain metres, measured from the target's bounding box (the default).
    pub const METRES_FROM_BOX: Self = Self {
        scale: 1.0,
        origin: StartOrigin::Box,
    };
    /// The earlier reading: units of 3.9 m about the target's centre.
    pub const LEGACY: Self = Self {
        scale: LEGACY_START_SCALE,
        origin: StartOrigin::Centre,
    };
}

/// How the other actors relate to the target's description.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Distractors {
    /// Actors keep the attributes they were spawned with and the target is drawn uniformly
    /// (the paper spawns its 50 actors at random).
    Random,
    /// Look-alike suppression (ours): targets whose phrase nobody shares are preferred, and
    /// each other actor with the target's phrase is re-drawn unless it keeps it with
    /// probability `lookalike_keep`.
    Distinct,
}

/// What a collision of the UAV does to the episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CollisionRule {
    /// Steps in contact are untracked; the UAV stops at the surface (or is pushed out of an
    /// actor that drove into it) and the episode goes on.
    Untracked,
    /// A collision ends the episode as a failure.
    Fail,
}

/// What the state `S_t` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateRule {
    /// The mean velocity over the last control step (the ticks since the previous observation).
    ControlStep,
    /// The velocity over the last 25 Hz tick.
    Tick,
}

/// Lower distance bounds per category, metres (the paper's `d_min`, which it never gives).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceFloors {
    pub vehicle: [f32; 3],
    pub pedestrian: [f32; 3],
}

impl DistanceFloors {
    /// No lower bound: the windows `[0, d_max]` are nested.
    pub const NESTED: Self = Self {
        vehicle: [0.0; 3],
        pedestrian: [0.0; 3],
    };
    /// Banded windows: each category starts where the previous one ends, so that "at a long
    /// distance" is only met farther than the suitable bound.
    pub const BANDED: Self = Self {
        vehicle: [0.0, VEHICLE_MAX_DISTANCE_M[0], VEHICLE_MAX_DISTANCE_M[1]],
        pedestrian: [
            0.0,
            PEDESTRIAN_MAX_DISTANCE_M[0],
            PEDESTRIAN_MAX_DISTANCE_M[1],
        ],
    };

    pub fn get(&self, target: TargetType, distance: DistanceCategory) -> f32 {
        match target {
            TargetType::Vehicle => self.vehicle[distance.index()],
            TargetType::Pedestrian => self.pedestrian[distance.index()],
        }
    }

    /// The same floor for every category.
    pub fn uniform(d_min: f32) -> Self {
        Self {
            vehicle: [d_min; 3],
            pedestrian: [d_min; 3],
        }
    }
}

/// Every reading of the paper that changes which episodes are drawn or how they are scored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    pub fov: FovRule,
    pub d_min: DistanceFloors,
    pub start: StartReading,
    pub distractors: Distractors,
    /// Probability that a look-alike keeps the target's phrase (with `Distinct`).
    pub lookalike_keep: f32,
    /// Probability of a plain "vehicle" / "pedestrian" instruction (ours).
    pub generic_phrase: f32,
    pub collisions: CollisionRule,
    pub state: StateRule,
    pub tolerance: u32,
    pub horizon: u32,
    /// The flight controller's altitude floor for the UAV centre, metres.
    pub min_altitude: f32,
    /// Where the towns' roads come from: CARLA's networks, as the paper's towns have them (the
    /// presets' source), or the procedural grid (that of a spec recorded without the field).
    #[serde(default = "RoadSource::before_carla")]
    pub roads: RoadSource,
}

impl Default for Protocol {
    fn default() -> Self {
        Self::preset("default").expect("the default preset exists")
    }
}

impl Protocol {
    /// The named presets.
    pub const PRESETS: [&'static str; 2] = ["default", "strict"];

    /// A named preset: `default` (the paper's text where it is clear, our documented reading
    /// where it is not) or `strict` (the whole box in view, banded distance windows and
    /// collisions as failures).
    pub fn preset(name: &str) -> Result<Self> {
        let default = Self {
            fov: FovRule::Centre,
            d_min: DistanceFloors::NESTED,
            start: StartReading::METRES_FROM_BOX,
            distractors: Distractors::Random,
            lookalike_keep: 0.15,
            generic_phrase: 0.1,
            collisions: CollisionRule::Untracked,
            state: StateRule::ControlStep,
            tolerance: TOLERANCE_STEPS,
            horizon: HORIZON_STEPS,
            min_altitude: MIN_ALTITUDE_M,
            roads: RoadSource::default(),
        };
        match name {
            "default" => Ok(default),
            "strict" => Ok(Self {
                fov: FovRule::Box,
                d_min: DistanceFloors::BANDED,
                collisions: CollisionRule::Fail,
                ..default
            }),
            _ => Err(invalid(
                "protocol",
                format!("{name:?}"),
                &format!("one of {}", Self::PRESETS.join(", ")),
            )),
        }
    }

    /// The preset this protocol equals, or "custom". The road source is not part of a preset's
    /// readings of the paper: the procedural towns under the default readings are "default".
    pub fn label(&self) -> &'static str {
        Self::PRESETS
            .iter()
            .find(|n| {
                Self::preset(n).is_ok_and(|p| {
                    p == Self {
                        roads: p.roads,
                        ..*self
                    }
                })
            })
            .copied()
            .unwrap_or("custom")
    }

    /// The tracking window `[d_min, d_max]` of a category, metres.
    pub fn window(&self, target: TargetType, distance: DistanceCategory) -> (f32, f32) {
        (
            self.d_min.get(target, distance),
            max_distance(target, distance),
        )
    }

    /// Parses a protocol from JSON (every field, no unknown ones) and validates it.
    pub fn from_json(text: &str) -> Result<Self> {
        let p: Self = serde_json::from_str(text)
            .map_err(|e| crate::error::CoreError::Spec(format!("bad protocol: {e}")))?;
        p.validate()?;
        Ok(p)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    pub fn validate(&self) -> Result<()> {
        if self.tolerance == 0 {
            return Err(invalid("tolerance", self.tolerance, "an integer >= 1"));
        }
        if self.horizon == 0 {
            return Err(invalid("horizon", self.horizon, "an integer >= 1"));
        }
        for (name, p) in [
            ("lookalike_keep", self.lookalike_keep),
            ("generic_phrase", self.generic_phrase),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(invalid(name, p, "a probability in [0, 1]"));
            }
        }
        if !(self.start.scale.is_finite() && self.start.scale > 0.0) {
            return Err(invalid(
                "start.scale",
                self.start.scale,
                "a finite number > 0",
            ));
        }
        if !(self.min_altitude.is_finite() && (0.0..=100.0).contains(&self.min_altitude)) {
            return Err(invalid(
                "min_altitude",
                self.min_altitude,
                "metres in [0, 100]",
            ));
        }
        for target in [TargetType::Vehicle, TargetType::Pedestrian] {
            for d in DistanceCategory::ALL {
                let (lo, hi) = self.window(target, d);
                if !(lo.is_finite() && lo >= 0.0 && lo < hi) {
                    return Err(invalid(
                        &format!("d_min.{}.{}", target.as_str(), d.as_str()),
                        lo,
                        &format!("a distance in [0, {hi}) m (below the category's bound)"),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_label_themselves() {
        for name in Protocol::PRESETS {
            let p = Protocol::preset(name).unwrap();
            p.validate().unwrap();
            assert_eq!(p.label(), name);
        }
        let custom = Protocol {
            fov: FovRule::Box,
            ..Protocol::default()
        };
        assert_eq!(custom.label(), "custom");
        assert!(Protocol::preset("lenient").is_err());
    }

    #[test]
    fn banded_windows_tile_the_nested_ones() {
        let strict = Protocol::preset("strict").unwrap();
        for target in [TargetType::Vehicle, TargetType::Pedestrian] {
            let mut prev = 0.0;
            for d in DistanceCategory::ALL {
                let (lo, hi) = strict.window(target, d);
                assert_eq!(lo, prev);
                assert!(hi > lo);
                prev = hi;
            }
        }
    }

    #[test]
    fn a_floor_at_or_above_the_bound_is_refused() {
        let p = Protocol {
            d_min: DistanceFloors::uniform(10.0),
            ..Protocol::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("d_min.pedestrian.close"), "{e}");
    }

    #[test]
    fn protocol_json_round_trip() {
        let p = Protocol::preset("strict").unwrap();
        let text = serde_json::to_string(&p).unwrap();
        assert!(text.contains("\"fov\":\"box\""), "{text}");
        let back: Protocol = serde_json::from_str(&text).unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn a_protocol_recorded_before_the_roads_field_reads_as_the_procedural_towns() {
        let carla = Protocol {
            roads: RoadSource::Carla,
            ..Protocol::default()
        };
        assert_eq!(
            carla.label(),
            "default",
            "the roads are not a preset's reading"
        );
        let mut json: serde_json::Value = serde_json::from_str(&carla.to_json()).unwrap();
        json.as_object_mut().unwrap().remove("roads");
        let old = Protocol::from_json(&json.to_string()).unwrap();
        assert_eq!(old.roads, RoadSource::Procedural);
        assert_eq!(
            Protocol {
                roads: carla.roads,
                ..old
            },
            carla
        );
    }
}
