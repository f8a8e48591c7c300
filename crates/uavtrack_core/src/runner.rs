//! Closed-loop episodes run entirely in Rust (built-in policies), and N worlds stepped together
//! over a rayon pool; both give the same numbers for any thread count.

use crate::episode::EpisodeSpec;
use crate::error::{invalid, CoreError, Result};
use crate::expert::ExpertMode;
use crate::scoring::EpisodeResult;
use crate::world::{Chunk, StepOutput, World, WorldConfig, CHUNK_LEN};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The built-in policies: the privileged expert (upper bound) and hovering (lower bound).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BuiltinPolicy {
    Expert,
    Perturbed,
    Wander,
    Hover,
}

impl BuiltinPolicy {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "expert" => Ok(Self::Expert),
            "perturbed" => Ok(Self::Perturbed),
            "wander" => Ok(Self::Wander),
            "hover" => Ok(Self::Hover),
            _ => Err(invalid(
                "policy",
                format!("{name:?}"),
                "one of \"expert\", \"perturbed\", \"wander\", \"hover\"",
            )),
        }
    }

    pub fn act(self, world: &mut World) -> Chunk {
        match self {
            Self::Expert => world.expert_chunk(ExpertMode::Expert),
            Self::Perturbed => world.expert_chunk(ExpertMode::Perturbed),
            Self::Wander => world.expert_chunk(ExpertMode::Wander),
            Self::Hover => [[0.0; 4]; CHUNK_LEN],
        }
    }
}

/// Runs one episode to its end.
pub fn run_episode(
    spec: &EpisodeSpec,
    policy: BuiltinPolicy,
    config: &WorldConfig,
) -> Result<EpisodeResult> {
    let mut world = World::new(spec.clone(), *config)?;
    while !world.done() {
        let chunk = policy.act(&mut world);
        world.step(&chunk)?;
    }
    Ok(world.result())
}

/// A rayon pool with exactly `threads` workers (0 = rayon's default).
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| invalid("threads", threads, &format!("a usable thread count ({e})")))
}

/// Runs many episodes in parallel; results come back in the order of `specs`.
pub fn run_episodes(
    specs: &[EpisodeSpec],
    policy: BuiltinPolicy,
    config: &WorldConfig,
    threads: usize,
) -> Result<Vec<EpisodeResult>> {
    pool(threads)?.install(|| {
        specs
            .par_iter()
            .map(|s| run_episode(s, policy, config))
            .collect()
    })
}

/// N worlds stepped together; each keeps its own episode.
pub struct VecWorld {
    pub worlds: Vec<World>,
    pool: rayon::ThreadPool,
}

impl VecWorld {
    pub fn new(specs: Vec<EpisodeSpec>, config: WorldConfig, threads: usize) -> Result<Self> {
        if specs.is_empty() {
            return Err(invalid("specs", 0, "at least one episode spec"));
        }
        let pool = pool(threads)?;
        let worlds = pool.install(|| {
            specs
                .into_par_iter()
                .map(|s| World::new(s, config))
                .collect::<Result<Vec<_>>>()
        })?;
        Ok(Self { worlds, pool })
    }

    pub fn len(&self) -> usize {
        self.worlds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.worlds.is_empty()
    }

    /// Replaces world `i` with a new episode.
    pub fn reset(&mut self, i: usize, spec: EpisodeSpec) -> Result<&StepOutput> {
        let n = self.worlds.len();
        let config = self
            .worlds
            .get(i)
            .ok_or_else(|| invalid("index", i, &format!("an index in [0, {n})")))?
            .config;
        self.worlds[i] = World::new(spec, config)?;
        Ok(self.worlds[i].last())
    }

    /// Steps every running world with its chunk (`chunks.len() == len()`); finished worlds are
    /// left as they are and report their last output.
    pub fn step(&mut self, chunks: &[Chunk]) -> Result<Vec<StepOutput>> {
        if chunks.len() != self.worlds.len() {
            return Err(CoreError::ActionShape {
                got: format!("[{}, {CHUNK_LEN}, 4]", chunks.len()),
                expected: format!("[{}, {CHUNK_LEN}, 4]", self.worlds.len()),
            });
        }
        let worlds = &mut self.worlds;
        self.pool.install(|| {
            worlds
                .par_iter_mut()
                .zip(chunks.par_iter())
                .map(|(w, c)| if w.done() { Ok(*w.last()) } else { w.step(c) })
                .collect()
        })
    }

    /// One step of every running world with a built-in policy, inside the pool.
    pub fn step_builtin(&mut self, policy: BuiltinPolicy) -> Result<Vec<StepOutput>> {
        let worlds = &mut self.worlds;
        self.pool.install(|| {
            worlds
                .par_iter_mut()
                .map(|w| {
                    if w.done() {
                        Ok(*w.last())
                    } else {
                        let c = policy.act(w);
                        w.step(&c)
                    }
                })
                .collect()
        })
    }

    /// The expert's chunks for every world (in parallel).
    pub fn expert_chunks(&mut self, mode: ExpertMode) -> Vec<Chunk> {
        let worlds = &mut self.worlds;
        self.pool.install(|| {
            worlds
                .par_iter_mut()
                .map(|w| w.expert_chunk(mode))
                .collect()
        })
    }

    /// The expert's continuous plans for all worlds (the collections' `action.plan`: the
    /// label of a state that another policy flew to).
    pub fn expert_plans(&mut self, mode: ExpertMode) -> Vec<Chunk> {
        let worlds = &mut self.worlds;
        self.pool.install(|| {
            worlds
                .par_iter_mut()
                .map(|w| w.expert_chunk_and_plan(mode).1)
                .collect()
        })
    }
}
