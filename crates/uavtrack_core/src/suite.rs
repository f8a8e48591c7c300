//! Suites as deterministic grids of episodes with a stable identity.
//!
//! An episode is defined by (suite, town, cell, index, suite seed) alone: its spec seed is a
//! hash of exactly these, so a filter (fewer towns, targets, distances or prompts) selects a
//! subset of the same episodes, bit for bit, and never renumbers the others.
//!
//! A suite has canonical towns and cells (a cell is a target type and distance, optionally
//! with an attribute phrase, as the zero-shot prompts need). The `k`-th episode of cell `c`
//! goes to town `(c + k) mod T` of the suite's `T` towns, so that even a few episodes per cell
//! visit every town, and is that town's episode `k div T` of the cell. Where a seed gives no
//! valid start (or no actor with the phrase), the next attempt hashes a higher attempt number.

use crate::actors::TargetType;
use crate::episode::EpisodeSpec;
use crate::error::{invalid, CoreError, Result};
use crate::protocol::Protocol;
use crate::rng::derive_seed;
use crate::runner::pool;
use crate::scoring::DistanceCategory;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Spec seeds stay below 2^53 so that every JSON reader keeps them exact.
const SEED_MASK: u64 = (1 << 53) - 1;
/// Attempts per episode for a cell of any actor of the type, and for a phrase cell (whose
/// phrase few episodes may have).
const ATTEMPTS: u32 = 64;
const PHRASE_ATTEMPTS: u32 = 20_000;

/// One cell of a suite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub target_type: TargetType,
    pub distance: DistanceCategory,
    /// The target's attribute phrase, if the cell asks for one (a seen phrase).
    #[serde(default)]
    pub phrase: Option<String>,
    /// The cell's name in episode keys, unique within the suite ("vehicle/close", "p07").
    pub label: String,
}

impl Cell {
    /// The six (target type, distance) cells of the paper's tables, vehicles first.
    pub fn standard() -> Vec<Cell> {
        [TargetType::Vehicle, TargetType::Pedestrian]
            .into_iter()
            .flat_map(|t| {
                DistanceCategory::ALL.into_iter().map(move |d| Cell {
                    target_type: t,
                    distance: d,
                    phrase: None,
                    label: format!("{}/{}", t.as_str(), d.as_str()),
                })
            })
            .collect()
    }
}

/// Where an episode sits in its suite, before it is sampled.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Slot {
    /// `suite/town/cell label/index`, e.g. `seen/Town05/vehicle/close/0003`.
    pub key: String,
    pub town: String,
    /// The cell's position in the suite's canonical cells.
    pub cell: usize,
    /// The episode's number among its town's episodes of the cell.
    pub index: u32,
}

/// One sampled episode of a suite.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SuiteEpisode {
    #[serde(flatten)]
    pub slot: Slot,
    pub spec: EpisodeSpec,
}

/// A suite's definition: its canonical towns and cells, the count per cell and the seed.
#[derive(Clone, Debug)]
pub struct SuiteGrid {
    pub suite: String,
    pub towns: Vec<String>,
    pub cells: Vec<Cell>,
    pub episodes_per_cell: u32,
    pub seed: u64,
    pub protocol: Protocol,
}

/// The spec seed of an episode: a hash of its identity and the attempt number.
pub fn episode_seed(
    suite: &str,
    town: &str,
    cell: &str,
    index: u32,
    suite_seed: u64,
    attempt: u32,
) -> u64 {
    derive_seed(
        suite_seed,
        &format!("{suite}|{town}|{cell}|{index}|{attempt}"),
    ) & SEED_MASK
}

impl SuiteGrid {
    pub fn validate(&self) -> Result<()> {
        if self.towns.is_empty() {
            return Err(invalid("towns", 0, "at least one town"));
        }
        for t in &self.towns {
            crate::town::town_style(t)?;
        }
        if self.cells.is_empty() {
            return Err(invalid("cells", 0, "at least one cell"));
        }
        for (i, c) in self.cells.iter().enumerate() {
            if self.cells[..i].iter().any(|o| o.label == c.label) {
                return Err(invalid("cells", &c.label, "unique cell labels"));
            }
        }
        if !(1..=100_000).contains(&self.episodes_per_cell) {
            return Err(invalid(
                "episodes_per_cell",
                self.episodes_per_cell,
                "an integer in [1, 100000]",
            ));
        }
        self.protocol.validate()
    }

    /// Every episode's place in the suite, in suite order (cell by cell).
    pub fn slots(&self) -> Vec<Slot> {
        let n = self.towns.len();
        let mut out = Vec::with_capacity(self.cells.len() * self.episodes_per_cell as usize);
        for (c, cell) in self.cells.iter().enumerate() {
            for k in 0..self.episodes_per_cell as usize {
                let town = &self.towns[(c + k) % n];
                let index = (k / n) as u32;
                out.push(Slot {
                    key: format!("{}/{town}/{}/{index:04}", self.suite, cell.label),
                    town: town.clone(),
                    cell: c,
                    index,
                });
            }
        }
        out
    }

    /// Samples one slot's episode.
    pub fn sample(&self, slot: &Slot) -> Result<EpisodeSpec> {
        let cell = &self.cells[slot.cell];
        let attempts = if cell.phrase.is_some() {
            PHRASE_ATTEMPTS
        } else {
            ATTEMPTS
        };
        for attempt in 0..attempts {
            let seed = episode_seed(
                &self.suite,
                &slot.town,
                &cell.label,
                slot.index,
                self.seed,
                attempt,
            );
            match EpisodeSpec::sample_for(
                &slot.town,
                seed,
                cell.target_type,
                cell.distance,
                &self.protocol,
                cell.phrase.as_deref(),
            ) {
                Ok(spec) => return Ok(spec),
                Err(CoreError::Sampling { .. }) => continue,
                Err(e) => return Err(e),
            }
        }
        Err(CoreError::Sampling {
            what: slot.key.clone(),
            why: format!("no seed of {attempts} attempts gave a valid episode"),
        })
    }

    /// The episodes of the slots that `keep` accepts, sampled in parallel, in suite order.
    pub fn build(&self, keep: impl Fn(&Slot) -> bool, threads: usize) -> Result<Vec<SuiteEpisode>> {
        self.validate()?;
        let slots: Vec<Slot> = self.slots().into_iter().filter(|s| keep(s)).collect();
        pool(threads)?.install(|| {
            slots
                .into_par_iter()
                .map(|slot| {
                    let spec = self.sample(&slot)?;
                    Ok(SuiteEpisode { slot, spec })
                })
                .collect()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::SEEN_TOWNS;

    fn seen(per_cell: u32) -> SuiteGrid {
        SuiteGrid {
            suite: "seen".into(),
            towns: SEEN_TOWNS.iter().map(|t| t.to_string()).collect(),
            cells: Cell::standard(),
            episodes_per_cell: per_cell,
            seed: 0,
            protocol: Protocol::default(),
        }
    }

    #[test]
    fn slots_spread_each_cell_over_the_towns() {
        let slots = seen(10).slots();
        assert_eq!(slots.len(), 60);
        for c in 0..6 {
            let towns: Vec<&str> = slots
                .iter()
                .filter(|s| s.cell == c)
                .map(|s| s.town.as_str())
                .collect();
            for t in SEEN_TOWNS {
                assert_eq!(towns.iter().filter(|x| **x == t).count(), 2);
            }
        }
        assert_eq!(slots[0].key, "seen/Town02/vehicle/close/0000");
        assert_eq!(slots[5].key, "seen/Town02/vehicle/close/0001");
    }

    #[test]
    fn a_filtered_build_is_a_subset_of_the_full_one() {
        let grid = seen(5);
        let full = grid.build(|_| true, 0).unwrap();
        let only = grid
            .build(|s| s.town == "Town05" && s.cell == 4, 0)
            .unwrap();
        assert!(!only.is_empty());
        for e in &only {
            assert!(full.contains(e));
        }
        // More episodes per cell add episodes without changing the first ones.
        let more = seen(10).build(|_| true, 0).unwrap();
        for e in &full {
            assert!(more.contains(e), "{}", e.slot.key);
        }
    }

    #[test]
    fn seeds_depend_on_every_part_of_the_identity() {
        let base = episode_seed("seen", "Town05", "vehicle/close", 3, 0, 0);
        assert!(base <= SEED_MASK);
        for other in [
            episode_seed("unseen", "Town05", "vehicle/close", 3, 0, 0),
            episode_seed("seen", "Town06", "vehicle/close", 3, 0, 0),
            episode_seed("seen", "Town05", "vehicle/far", 3, 0, 0),
            episode_seed("seen", "Town05", "vehicle/close", 4, 0, 0),
            episode_seed("seen", "Town05", "vehicle/close", 3, 1, 0),
            episode_seed("seen", "Town05", "vehicle/close", 3, 0, 1),
        ] {
            assert_ne!(base, other);
        }
    }
}
