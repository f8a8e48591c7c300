//! The paper's scoring: the per-step tracked flag, fatal failure after a run of untracked steps,
//! success at the horizon, and SR / ATF aggregated over episodes and groups.

use crate::actors::TargetType;
use crate::intervals::{atf_interval, sr_interval};
use crate::measures::Measures;
use crate::protocol::{CollisionRule, Protocol};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum DistanceCategory {
    Close,
    Suitable,
    Far,
}

impl DistanceCategory {
    pub const ALL: [DistanceCategory; 3] = [Self::Close, Self::Suitable, Self::Far];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Close => "close",
            Self::Suitable => "suitable",
            Self::Far => "far",
        }
    }

    /// The instruction's word for the category ("far" is spoken as "long").
    pub fn instruction_word(self) -> &'static str {
        match self {
            Self::Close => "close",
            Self::Suitable => "suitable",
            Self::Far => "long",
        }
    }

    /// Position in [`Self::ALL`] (and in the protocol's per-category tables).
    pub fn index(self) -> usize {
        match self {
            Self::Close => 0,
            Self::Suitable => 1,
            Self::Far => 2,
        }
    }

    /// The paper's upper bound of the category (3-D distance to the target centre, metres).
    pub fn max_distance(self, target: TargetType) -> f32 {
        crate::protocol::max_distance(target, self)
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Termination {
    #[default]
    Running,
    /// Reached the horizon with no fatal failure.
    Success,
    /// Fatal failure: `tolerance` consecutive untracked steps.
    Lost,
    /// The UAV hit a building, an obstacle, an actor or the ground.
    Collision,
}

impl Termination {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Running => "running",
            Self::Success => "success",
            Self::Lost => "lost",
            Self::Collision => "collision",
        }
    }
}

/// What the scorer saw at one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepScore {
    pub valid_control: bool,
    pub in_fov: bool,
    pub visible_fraction: f32,
    pub distance: f32,
    pub in_range: bool,
    pub tracked: bool,
    pub consecutive_misses: u32,
}

impl std::str::FromStr for DistanceCategory {
    type Err = crate::CoreError;

    /// `"close"`, `"suitable"`, `"far"` (or the instruction's word `"long"`).
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "close" => Ok(Self::Close),
            "suitable" => Ok(Self::Suitable),
            "far" | "long" => Ok(Self::Far),
            _ => Err(crate::error::invalid(
                "distance",
                format!("{s:?}"),
                "\"close\", \"suitable\" or \"far\"",
            )),
        }
    }
}

/// The rules one episode is scored by: its category's window and the protocol's limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScoringRules {
    pub tolerance: u32,
    pub horizon: u32,
    pub d_min: f32,
    pub d_max: f32,
    pub collisions: CollisionRule,
}

impl ScoringRules {
    /// The rules of a category under a protocol.
    pub fn of(protocol: &Protocol, target: TargetType, distance: DistanceCategory) -> Self {
        let (d_min, d_max) = protocol.window(target, distance);
        Self {
            tolerance: protocol.tolerance,
            horizon: protocol.horizon,
            d_min,
            d_max,
            collisions: protocol.collisions,
        }
    }

    /// Whether a distance lies in the window (both bounds inside).
    pub fn in_range(&self, distance: f32) -> bool {
        distance.is_finite() && distance >= self.d_min && distance <= self.d_max
    }
}

/// Scores one episode step by step.
#[derive(Clone, Debug)]
pub struct EpisodeScorer {
    pub rules: ScoringRules,
    pub steps: u32,
    pub tracked_steps: u32,
    pub consecutive_misses: u32,
    pub invalid_controls: u32,
    /// Steps in which the UAV touched something or an actor drove into it.
    pub contact_steps: u32,
    pub termination: Termination,
}

impl EpisodeScorer {
    pub fn new(rules: ScoringRules) -> Self {
        Self {
            rules,
            steps: 0,
            tracked_steps: 0,
            consecutive_misses: 0,
            invalid_controls: 0,
            contact_steps: 0,
            termination: Termination::Running,
        }
    }

    pub fn done(&self) -> bool {
        self.termination != Termination::Running
    }

    /// Records one step. A step in contact is untracked; under [`CollisionRule::Fail`] it also
    /// ends the episode.
    pub fn record(
        &mut self,
        valid_control: bool,
        in_fov: bool,
        visible_fraction: f32,
        distance: f32,
        contact: bool,
    ) -> StepScore {
        debug_assert!(!self.done());
        self.steps += 1;
        let in_range = self.rules.in_range(distance);
        let tracked = !contact && valid_control && in_fov && visible_fraction > 0.0 && in_range;
        self.invalid_controls += u32::from(!valid_control);
        self.contact_steps += u32::from(contact);
        if tracked {
            self.tracked_steps += 1;
            self.consecutive_misses = 0;
        } else {
            self.consecutive_misses += 1;
        }
        if contact && self.rules.collisions == CollisionRule::Fail {
            self.termination = Termination::Collision;
        } else if self.consecutive_misses >= self.rules.tolerance {
            self.termination = Termination::Lost;
        } else if self.steps >= self.rules.horizon {
            self.termination = Termination::Success;
        }
        StepScore {
            valid_control,
            in_fov,
            visible_fraction,
            distance,
            in_range,
            tracked,
            consecutive_misses: self.consecutive_misses,
        }
    }
}

/// One finished episode, as reported and aggregated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    pub town: String,
    pub seed: u64,
    pub target_type: TargetType,
    pub distance: DistanceCategory,
    pub instruction: String,
    pub steps: u32,
    pub tracked_steps: u32,
    pub success: bool,
    pub termination: Termination,
    /// Whether the UAV was ever in contact with anything.
    pub collision: bool,
    /// Steps in contact (each untracked).
    #[serde(default)]
    pub contact_steps: u32,
    pub invalid_controls: u32,
    /// Distance, band, pixel size, speed and look-alike measures (see [`crate::measures`]).
    #[serde(flatten)]
    pub measures: Measures,
}

#[cfg(test)]
impl EpisodeResult {
    /// A finished 500-step episode for aggregation tests: lost or a success, with the
    /// tracked steps given and no measures.
    pub(crate) fn finished(
        town: &str,
        target_type: TargetType,
        distance: DistanceCategory,
        tracked_steps: u32,
        success: bool,
    ) -> Self {
        Self {
            town: town.into(),
            seed: 0,
            target_type,
            distance,
            instruction: String::new(),
            steps: 500,
            tracked_steps,
            success,
            termination: if success {
                Termination::Success
            } else {
                Termination::Lost
            },
            collision: false,
            contact_steps: 0,
            invalid_controls: 0,
            measures: Measures::default(),
        }
    }
}

/// What aggregation needs of one episode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Outcome {
    pub success: bool,
    pub collision: bool,
    pub tracked_steps: u32,
}

impl From<&EpisodeResult> for Outcome {
    fn from(r: &EpisodeResult) -> Self {
        Self {
            success: r.success,
            collision: r.collision,
            tracked_steps: r.tracked_steps,
        }
    }
}

/// SR and ATF of a set of episodes, each with its 95% interval (see [`crate::intervals`]).
///
/// No episodes give zeros throughout, with `sr_ci` [0, 1] (nothing is known) and `atf_ci`
/// [0, 0]; one episode gives the Wilson interval of 0/1 or 1/1 and the zero-width ATF interval
/// at its tracked steps. Nothing is ever NaN.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Aggregate {
    pub episodes: u32,
    pub successes: u32,
    pub collisions: u32,
    /// Success rate, a fraction.
    pub sr: f64,
    /// Wilson score interval of `sr` (fractions).
    #[serde(serialize_with = "interval")]
    pub sr_ci: [f64; 2],
    /// Average tracked frames.
    pub atf: f64,
    /// Percentile bootstrap interval of `atf` (frames).
    #[serde(serialize_with = "interval")]
    pub atf_ci: [f64; 2],
}

/// An interval as the sequence `[lo, hi]`, in JSON and in Python alike (serde would make a
/// fixed-size array a tuple).
fn interval<S: serde::Serializer>(bounds: &[f64; 2], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(bounds)
}

/// Aggregates episode outcomes.
pub fn aggregate_outcomes(outcomes: impl IntoIterator<Item = Outcome>) -> Aggregate {
    let (mut episodes, mut successes, mut collisions) = (0u32, 0u32, 0u32);
    let mut tracked = Vec::new();
    for o in outcomes {
        episodes += 1;
        successes += u32::from(o.success);
        collisions += u32::from(o.collision);
        tracked.push(o.tracked_steps);
    }
    let (sr, atf) = if episodes > 0 {
        let total: u64 = tracked.iter().map(|&t| u64::from(t)).sum();
        let n = f64::from(episodes);
        (f64::from(successes) / n, total as f64 / n)
    } else {
        (0.0, 0.0)
    };
    Aggregate {
        episodes,
        successes,
        collisions,
        sr,
        sr_ci: sr_interval(successes, episodes),
        atf,
        atf_ci: atf_interval(&tracked),
    }
}

pub fn aggregate<'a>(results: impl IntoIterator<Item = &'a EpisodeResult>) -> Aggregate {
    aggregate_outcomes(results.into_iter().map(Outcome::from))
}

/// Aggregates of (group key, outcome) pairs, one per key.
pub fn aggregate_keyed<K: Ord>(
    items: impl IntoIterator<Item = (K, Outcome)>,
) -> BTreeMap<K, Aggregate> {
    let mut groups: BTreeMap<K, Vec<Outcome>> = BTreeMap::new();
    for (k, o) in items {
        groups.entry(k).or_default().push(o);
    }
    groups
        .into_iter()
        .map(|(k, v)| (k, aggregate_outcomes(v)))
        .collect()
}

/// Aggregates grouped by a key (town, target type, distance category, or any combination).
pub fn aggregate_by<K: Ord>(
    results: &[EpisodeResult],
    key: impl Fn(&EpisodeResult) -> K,
) -> BTreeMap<K, Aggregate> {
    aggregate_keyed(results.iter().map(|r| (key(r), Outcome::from(r))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(trace: &[bool], rules: ScoringRules) -> EpisodeScorer {
        let mut s = EpisodeScorer::new(rules);
        for &tracked in trace {
            if s.done() {
                break;
            }
            s.record(true, true, if tracked { 1.0 } else { 0.0 }, 10.0, false);
        }
        s
    }

    fn cfg(horizon: u32) -> ScoringRules {
        ScoringRules {
            tolerance: 15,
            horizon,
            d_min: 0.0,
            d_max: 25.0,
            collisions: CollisionRule::Fail,
        }
    }

    #[test]
    fn fifteen_misses_are_fatal_fourteen_are_not() {
        let mut trace = vec![true; 10];
        trace.extend(vec![false; 14]);
        trace.extend(vec![true; 26]);
        let s = run(&trace, cfg(50));
        assert_eq!(s.termination, Termination::Success);
        assert_eq!(s.tracked_steps, 36);

        let mut trace = vec![true; 10];
        trace.extend(vec![false; 15]);
        trace.extend(vec![true; 25]);
        let s = run(&trace, cfg(50));
        assert_eq!(s.termination, Termination::Lost);
        assert_eq!(s.steps, 25);
        assert_eq!(s.tracked_steps, 10);
    }

    #[test]
    fn recovery_after_a_short_loss() {
        let trace: Vec<bool> = (0..40).map(|i| !(5..12).contains(&i)).collect();
        let s = run(&trace, cfg(40));
        assert_eq!(s.termination, Termination::Success);
        assert_eq!(s.tracked_steps, 33);
        assert_eq!(s.consecutive_misses, 0);
    }

    #[test]
    fn success_exactly_at_the_horizon() {
        let s = run(&[true; 499], cfg(500));
        assert_eq!(s.termination, Termination::Running);
        let s = run(&[true; 500], cfg(500));
        assert_eq!(s.termination, Termination::Success);
        assert_eq!(s.steps, 500);
    }

    #[test]
    fn a_miss_run_ending_on_the_last_step_is_still_fatal() {
        let mut trace = vec![true; 35];
        trace.extend(vec![false; 15]);
        let s = run(&trace, cfg(50));
        assert_eq!(s.termination, Termination::Lost);
    }

    #[test]
    fn collision_ends_as_failure() {
        let mut s = EpisodeScorer::new(cfg(100));
        s.record(true, true, 1.0, 10.0, false);
        let step = s.record(true, true, 1.0, 10.0, true);
        assert!(!step.tracked);
        assert_eq!(s.termination, Termination::Collision);
        assert_eq!(s.tracked_steps, 1);
    }

    #[test]
    fn contact_under_the_untracked_rule_only_costs_the_step() {
        let rules = ScoringRules {
            collisions: CollisionRule::Untracked,
            ..cfg(100)
        };
        let mut s = EpisodeScorer::new(rules);
        s.record(true, true, 1.0, 10.0, false);
        assert!(!s.record(true, true, 1.0, 10.0, true).tracked);
        assert!(!s.done());
        assert!(s.record(true, true, 1.0, 10.0, false).tracked);
        assert_eq!((s.tracked_steps, s.contact_steps), (2, 1));
        // Fifteen steps in contact in a row are a fatal failure like any other misses.
        for _ in 0..15 {
            s.record(true, true, 1.0, 10.0, true);
        }
        assert_eq!(s.termination, Termination::Lost);
    }

    #[test]
    fn each_condition_is_needed() {
        let mut s = EpisodeScorer::new(ScoringRules {
            d_min: 2.0,
            ..cfg(100)
        });
        assert!(s.record(true, true, 0.2, 10.0, false).tracked);
        assert!(!s.record(false, true, 1.0, 10.0, false).tracked); // invalid control
        assert!(!s.record(true, false, 1.0, 10.0, false).tracked); // out of view
        assert!(!s.record(true, true, 0.0, 10.0, false).tracked); // fully occluded
        assert!(!s.record(true, true, 1.0, 25.01, false).tracked); // too far
        assert!(s.record(true, true, 1.0, 25.0, false).tracked); // boundary is inside
        assert!(!s.record(true, true, 1.0, 1.9, false).tracked); // closer than d_min
        assert!(!s.record(true, true, 1.0, f32::NAN, false).tracked);
        assert_eq!(s.invalid_controls, 1);
    }

    #[test]
    fn distance_categories_match_the_paper() {
        use DistanceCategory::*;
        use TargetType::*;
        let v: Vec<f32> = DistanceCategory::ALL
            .iter()
            .map(|c| c.max_distance(Vehicle))
            .collect();
        let p: Vec<f32> = DistanceCategory::ALL
            .iter()
            .map(|c| c.max_distance(Pedestrian))
            .collect();
        assert_eq!(v, vec![25.0, 35.0, 40.0]);
        assert_eq!(p, vec![10.0, 15.0, 20.0]);
        assert_eq!(Far.instruction_word(), "long");
        assert_eq!(Close.as_str(), "close");
    }

    #[test]
    fn aggregates_known_sr_and_atf() {
        let mk = |town: &str, tracked: u32, success: bool| {
            EpisodeResult::finished(
                town,
                TargetType::Vehicle,
                DistanceCategory::Close,
                tracked,
                success,
            )
        };
        let rs = vec![
            mk("A", 500, true),
            mk("A", 100, false),
            mk("B", 300, true),
            mk("B", 0, false),
        ];
        let all = aggregate(&rs);
        assert_eq!(all.episodes, 4);
        assert!((all.sr - 0.5).abs() < 1e-12);
        assert!((all.atf - 225.0).abs() < 1e-12);
        assert_eq!(all.sr_ci, sr_interval(2, 4));
        assert_eq!(all.atf_ci, atf_interval(&[500, 100, 300, 0]));
        let by = aggregate_by(&rs, |r| r.town.clone());
        assert!((by["A"].atf - 300.0).abs() < 1e-12);
        assert!((by["B"].sr - 0.5).abs() < 1e-12);
        assert!(by["A"].atf_ci[0] >= 100.0 && by["A"].atf_ci[1] <= 500.0);
    }

    #[test]
    fn aggregates_of_one_and_of_no_episode_have_finite_intervals() {
        let one = aggregate_outcomes([Outcome {
            success: true,
            collision: false,
            tracked_steps: 500,
        }]);
        assert_eq!((one.episodes, one.sr, one.atf), (1, 1.0, 500.0));
        assert!((one.sr_ci[0] - 0.206_549).abs() < 1e-5 && one.sr_ci[1] == 1.0);
        assert_eq!(one.atf_ci, [500.0, 500.0]);
        let none = aggregate_outcomes([]);
        assert_eq!((none.episodes, none.sr, none.atf), (0, 0.0, 0.0));
        assert_eq!((none.sr_ci, none.atf_ci), ([0.0, 1.0], [0.0, 0.0]));
        let json = serde_json::to_string(&one).unwrap();
        assert!(json.contains("\"sr_ci\":[0.2065") && json.contains("\"atf_ci\":[500.0,500.0]"));
    }

    #[test]
    fn keyed_aggregation_groups_by_key() {
        let o = |success, tracked_steps| Outcome {
            success,
            collision: false,
            tracked_steps,
        };
        let by = aggregate_keyed([
            ("b", o(true, 500)),
            ("a", o(false, 10)),
            ("b", o(false, 20)),
        ]);
        assert_eq!(by.keys().copied().collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(
            (by["b"].episodes, by["b"].successes, by["b"].atf),
            (2, 1, 260.0)
        );
        assert_eq!(by["a"].sr_ci, sr_interval(0, 1));
    }
}
