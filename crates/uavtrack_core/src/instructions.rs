//! The seen instruction vocabulary: the paper's grammar over the attributes our city spawns.
//!
//! `Track the [attribute] at a [close|suitable|long] distance.` The paper counts 136 seen
//! prompts but lists them only in its repository, so ours are derived from what the city can
//! actually show: every colour of every vehicle palette (car "vehicle", "bicycle",
//! "motorcycle"), the six pedestrian age x gender phrases, at all three distances, and the
//! plain class names ("vehicle", "pedestrian") at the suitable and long distances only, as in
//! the paper's zero-shot table, where no plain-class prompt is a close one. That is
//! 38 x 3 + 6 x 3 + 2 x 2 = 136.

use crate::actors::{palette, ActorKind, TargetType};
use crate::colors::palette_names;
use crate::episode::base_instruction;
use crate::scoring::DistanceCategory;
use serde::{Deserialize, Serialize};

/// One instruction of the seen vocabulary.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeenInstruction {
    pub target_type: TargetType,
    pub phrase: String,
    pub distance: DistanceCategory,
    pub instruction: String,
}

const AGES: [&str; 3] = ["adult", "teenager", "child"];
const GENDERS: [&str; 2] = ["male", "female"];

/// Whether `phrase` is a plain class name rather than an attribute phrase.
pub fn is_plain(phrase: &str) -> bool {
    phrase == "vehicle" || phrase == "pedestrian"
}

/// Whether the vocabulary pairs `phrase` with `distance` (plain names are never close).
pub fn pairs_with(phrase: &str, distance: DistanceCategory) -> bool {
    !(is_plain(phrase) && distance == DistanceCategory::Close)
}

/// The attribute phrases of a target type, in a fixed order, plain class name last.
pub fn seen_phrases(target_type: TargetType) -> Vec<String> {
    let mut out = Vec::new();
    match target_type {
        TargetType::Vehicle => {
            for (kind, noun) in [
                (ActorKind::Car, "vehicle"),
                (ActorKind::Bicycle, "bicycle"),
                (ActorKind::Motorcycle, "motorcycle"),
            ] {
                out.extend(
                    palette_names(palette(kind))
                        .into_iter()
                        .map(|c| format!("{c} {noun}")),
                );
            }
        }
        TargetType::Pedestrian => {
            for age in AGES {
                for gender in GENDERS {
                    out.push(format!("{age} {gender} pedestrian"));
                }
            }
        }
    }
    out.push(target_type.as_str().to_string());
    out
}

/// The 136 seen instructions: vehicles, then pedestrians; per phrase close, suitable, long.
pub fn seen_instructions() -> Vec<SeenInstruction> {
    let mut out = Vec::with_capacity(crate::protocol::N_SEEN_PROMPTS);
    for target_type in [TargetType::Vehicle, TargetType::Pedestrian] {
        for phrase in seen_phrases(target_type) {
            for distance in DistanceCategory::ALL {
                if pairs_with(&phrase, distance) {
                    out.push(SeenInstruction {
                        target_type,
                        instruction: base_instruction(&phrase, distance),
                        phrase: phrase.clone(),
                        distance,
                    });
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{episode_actors, EpisodeSpec};
    use crate::protocol::Protocol;
    use crate::town::Town;
    use crate::CoreError;
    use std::collections::HashSet;

    #[test]
    fn the_vocabulary_has_136_distinct_instructions() {
        let seen = seen_instructions();
        assert_eq!(seen.len(), 136);
        let distinct: HashSet<_> = seen.iter().map(|s| s.instruction.as_str()).collect();
        assert_eq!(distinct.len(), 136);
        let veh = seen
            .iter()
            .filter(|s| s.target_type == TargetType::Vehicle)
            .count();
        assert_eq!(veh, 38 * 3 + 2);
    }

    #[test]
    fn sampled_instructions_are_in_the_vocabulary() {
        let seen: HashSet<_> = seen_instructions()
            .into_iter()
            .map(|s| s.instruction)
            .collect();
        let options = Protocol {
            generic_phrase: 0.5,
            ..Protocol::default()
        };
        for seed in 0..12 {
            for tt in [TargetType::Vehicle, TargetType::Pedestrian] {
                for d in DistanceCategory::ALL {
                    let spec = EpisodeSpec::sample("Town02", seed, tt, d, &options).unwrap();
                    assert!(seen.contains(&spec.instruction), "{}", spec.instruction);
                }
            }
        }
    }

    #[test]
    fn a_target_phrase_can_be_asked_for() {
        let opts = Protocol::default();
        let town = Town::get("Town05", opts.roads).unwrap();
        let (vehicle, suitable) = (TargetType::Vehicle, DistanceCategory::Suitable);
        let mut found = 0;
        for seed in 0..40 {
            let phrase = Some("red bicycle");
            match EpisodeSpec::sample_for("Town05", seed, vehicle, suitable, &opts, phrase) {
                Ok(spec) => {
                    assert_eq!(
                        spec.instruction,
                        "Track the red bicycle at a suitable distance."
                    );
                    let actors = episode_actors(&town, seed, spec.target, &spec.protocol);
                    assert_eq!(actors.list[spec.target].attrs.phrase(), "red bicycle");
                    found += 1;
                }
                Err(CoreError::Sampling { .. }) => {}
                Err(e) => panic!("{e}"),
            }
        }
        assert!(found > 0, "no red bicycle in 40 episodes");
        let bad = EpisodeSpec::sample_for("Town05", 0, vehicle, suitable, &opts, Some("red cow"));
        assert!(matches!(bad, Err(CoreError::InvalidParameter { .. })));
    }
}
