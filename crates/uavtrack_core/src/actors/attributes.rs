//! What an actor looks like (kind, paint, clothes, age, gender, size, model), sampled per
//! actor; the instruction's attribute phrase is made from it.

use super::ActorKind;
use crate::colors::{color_name, BICYCLE_PAINTS, CAR_PAINTS, MOTORCYCLE_PAINTS};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgeBracket {
    Adult,
    Teenager,
    Child,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Gender {
    Male,
    Female,
}

/// What an actor looks like; its instruction phrase derives from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Attributes {
    pub kind: ActorKind,
    /// Body paint for vehicles, shirt for pedestrians.
    pub color: [u8; 3],
    /// Trousers / skirt for pedestrians, rider's clothing for two-wheelers.
    pub secondary: [u8; 3],
    pub age: Option<AgeBracket>,
    pub gender: Option<Gender>,
    /// Length, width, height in metres.
    pub size: [f32; 3],
    /// A model name (sedan, suv, ...), for people and the renderer.
    pub model: String,
}

impl Attributes {
    /// The attribute phrase of the instruction grammar ("red bicycle", "child female pedestrian").
    pub fn phrase(&self) -> String {
        match self.kind {
            ActorKind::Car => format!("{} vehicle", color_name(self.color)),
            ActorKind::Bicycle | ActorKind::Motorcycle => {
                format!("{} {}", color_name(self.color), self.kind.as_str())
            }
            ActorKind::Pedestrian => {
                let age = match self.age.unwrap_or(AgeBracket::Adult) {
                    AgeBracket::Adult => "adult",
                    AgeBracket::Teenager => "teenager",
                    AgeBracket::Child => "child",
                };
                let gender = match self.gender.unwrap_or(Gender::Male) {
                    Gender::Male => "male",
                    Gender::Female => "female",
                };
                format!("{age} {gender} pedestrian")
            }
        }
    }

    /// The plain phrase of the actor's type ("vehicle" / "pedestrian").
    pub fn generic_phrase(&self) -> &'static str {
        self.kind.target_type().as_str()
    }

    pub fn color_name(&self) -> Option<&'static str> {
        (self.kind != ActorKind::Pedestrian).then(|| color_name(self.color))
    }
}

const CAR_MODELS: [(&str, [f32; 3]); 5] = [
    ("sedan", [4.6, 1.8, 1.45]),
    ("hatchback", [4.0, 1.75, 1.5]),
    ("suv", [4.8, 1.95, 1.8]),
    ("van", [5.1, 2.0, 2.1]),
    ("coupe", [4.4, 1.8, 1.3]),
];
const CLOTHES: [[u8; 3]; 12] = [
    [200, 40, 40],
    [40, 70, 160],
    [240, 240, 235],
    [30, 30, 35],
    [60, 130, 70],
    [230, 200, 60],
    [120, 80, 150],
    [220, 120, 60],
    [110, 110, 115],
    [150, 100, 70],
    [70, 160, 190],
    [230, 150, 170],
];

/// The paints a vehicle kind comes in (pedestrians have clothes, not paint).
pub fn palette(kind: ActorKind) -> &'static [([u8; 3], f32)] {
    match kind {
        ActorKind::Bicycle => &BICYCLE_PAINTS,
        ActorKind::Motorcycle => &MOTORCYCLE_PAINTS,
        ActorKind::Car | ActorKind::Pedestrian => &CAR_PAINTS,
    }
}

pub(super) fn paint(kind: ActorKind, rng: &mut Rng) -> [u8; 3] {
    let paints = palette(kind);
    let weights: Vec<f32> = paints.iter().map(|p| p.1).collect();
    paints[rng.weighted(&weights)].0
}

pub fn sample_vehicle_attributes(rng: &mut Rng) -> Attributes {
    let kind = match rng.weighted(&[0.7, 0.15, 0.15]) {
        0 => ActorKind::Car,
        1 => ActorKind::Bicycle,
        _ => ActorKind::Motorcycle,
    };
    let (model, size) = match kind {
        ActorKind::Car => {
            let (m, s) = *rng.pick(&CAR_MODELS);
            (m, s)
        }
        ActorKind::Bicycle => ("bicycle", [1.8, 0.6, 1.75]),
        _ => ("motorcycle", [2.1, 0.8, 1.5]),
    };
    Attributes {
        kind,
        color: paint(kind, rng),
        secondary: *rng.pick(&CLOTHES),
        age: None,
        gender: None,
        size,
        model: model.to_string(),
    }
}

pub fn sample_pedestrian_attributes(rng: &mut Rng) -> Attributes {
    let age = match rng.weighted(&[0.6, 0.2, 0.2]) {
        0 => AgeBracket::Adult,
        1 => AgeBracket::Teenager,
        _ => AgeBracket::Child,
    };
    let gender = if rng.chance(0.5) {
        Gender::Male
    } else {
        Gender::Female
    };
    let height = match (age, gender) {
        (AgeBracket::Adult, Gender::Male) => rng.range(1.70, 1.88),
        (AgeBracket::Adult, Gender::Female) => rng.range(1.58, 1.74),
        (AgeBracket::Teenager, _) => rng.range(1.45, 1.70),
        (AgeBracket::Child, _) => rng.range(1.00, 1.35),
    };
    let width = 0.5 * height / 1.75 + 0.1;
    Attributes {
        kind: ActorKind::Pedestrian,
        color: *rng.pick(&CLOTHES),
        secondary: *rng.pick(&CLOTHES),
        age: Some(age),
        gender: Some(gender),
        size: [0.35 * height / 1.75 + 0.1, width, height],
        model: "walker".to_string(),
    }
}
