//! The summary of a set of episode results, the one aggregation that `summary.json`, the
//! tables, the progress bar and the per-town and per-group views read: SR and ATF with 95%
//! intervals overall and per town, target type, distance, cell, town x cell and zero-shot
//! group, the paper's prompt-sensitivity normalisation, and the per-episode measures' slices.
//! One schema, built here; the bindings convert it.

use crate::actors::TargetType;
use crate::intervals::{IntervalMethod, INTERVAL_METHOD};
use crate::measures::{slices, Slices};
use crate::protocol::SUBSTITUTION_GROUPS;
use crate::scoring::{aggregate, aggregate_by, aggregate_keyed, Aggregate, EpisodeResult, Outcome};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet};

/// Aggregates by group name.
pub type Groups = BTreeMap<String, Aggregate>;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub overall: Aggregate,
    pub by_town: Groups,
    pub by_target: Groups,
    pub by_distance: Groups,
    /// Keyed `"target/distance"`.
    pub by_cell: Groups,
    /// Keyed by town, then `"target/distance"`.
    pub by_town_cell: BTreeMap<String, Groups>,
    /// Keyed `"group/target"`; only episodes of the zero-shot suite have a group.
    #[serde(skip_serializing_if = "Groups::is_empty")]
    pub by_group: Groups,
    /// Only when some episode has a group.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prompt_sensitivity: Option<Sensitivity>,
    /// How the intervals are made.
    pub intervals: IntervalMethod,
    #[serde(flatten)]
    pub slices: Slices,
}

/// One column of the prompt-sensitivity table: per substitution group, the ratio to the
/// lowest group of its town, averaged over the towns that could be normalised.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Normalised {
    /// None where no town could be normalised.
    pub normalised: BTreeMap<&'static str, Option<f64>>,
    pub towns: Vec<String>,
}

/// Per target type, then per metric (`"atf"`, `"sr"`).
pub type Sensitivity = BTreeMap<&'static str, BTreeMap<&'static str, Normalised>>;

/// The summary of `results`; `groups[i]` is the zero-shot substitution group of episode `i`
/// (empty, or None for every episode, outside the zero-shot suite).
pub fn summarize(results: &[EpisodeResult], groups: &[Option<String>]) -> Summary {
    let cell = |r: &EpisodeResult| format!("{}/{}", r.target_type.as_str(), r.distance.as_str());
    let mut by_town_cell: BTreeMap<String, Groups> = BTreeMap::new();
    for ((town, cell), agg) in aggregate_by(results, |r| (r.town.clone(), cell(r))) {
        by_town_cell.entry(town).or_default().insert(cell, agg);
    }
    let grouped: Vec<(&EpisodeResult, &str)> = results
        .iter()
        .zip(groups)
        .filter_map(|(r, g)| g.as_deref().map(|g| (r, g)))
        .collect();
    let by_group = aggregate_keyed(
        grouped
            .iter()
            .map(|(r, g)| (format!("{g}/{}", r.target_type.as_str()), Outcome::from(*r))),
    );
    Summary {
        overall: aggregate(results),
        by_town: aggregate_by(results, |r| r.town.clone()),
        by_target: aggregate_by(results, |r| r.target_type.as_str().to_string()),
        by_distance: aggregate_by(results, |r| r.distance.as_str().to_string()),
        by_cell: aggregate_by(results, cell),
        by_town_cell,
        by_group,
        prompt_sensitivity: (!grouped.is_empty()).then(|| prompt_sensitivity(&grouped)),
        intervals: INTERVAL_METHOD,
        slices: slices(results),
    }
}

/// Reads one metric of an aggregate.
type Metric = fn(&Aggregate) -> f64;

/// The paper's intra-map normalisation over the zero-shot substitution groups.
///
/// Per town and target type, the lowest of the three groups' ATF (and SR) is 1.0 and the
/// other groups are divided by it; the ratios are then averaged over the towns. A town
/// missing a group, or whose lowest value is 0, cannot be normalised and is skipped.
fn prompt_sensitivity(grouped: &[(&EpisodeResult, &str)]) -> Sensitivity {
    let stats = aggregate_keyed(grouped.iter().map(|(r, g)| {
        let key = (r.town.as_str(), r.target_type.as_str(), *g);
        (key, Outcome::from(*r))
    }));
    let towns: BTreeSet<&str> = grouped.iter().map(|(r, _)| r.town.as_str()).collect();
    let metrics: [(&str, Metric); 2] = [("atf", |a| a.atf), ("sr", |a| a.sr)];
    let mut out = Sensitivity::new();
    for target in TargetType::ALL.map(TargetType::as_str) {
        for (metric, read) in metrics {
            let mut ratios: BTreeMap<&'static str, Vec<f64>> = SUBSTITUTION_GROUPS
                .iter()
                .map(|g| (*g, Vec::new()))
                .collect();
            let mut used = Vec::new();
            for town in &towns {
                let values: Option<Vec<f64>> = SUBSTITUTION_GROUPS
                    .iter()
                    .map(|g| stats.get(&(*town, target, *g)).map(read))
                    .collect();
                let Some(values) = values else { continue };
                let low = values.iter().copied().fold(f64::INFINITY, f64::min);
                if low <= 0.0 {
                    continue;
                }
                for (g, v) in SUBSTITUTION_GROUPS.iter().zip(values) {
                    ratios.entry(g).or_default().push(v / low);
                }
                used.push(town.to_string());
            }
            let normalised = ratios
                .into_iter()
                .map(|(g, r)| {
                    (
                        g,
                        (!r.is_empty()).then(|| r.iter().sum::<f64>() / r.len() as f64),
                    )
                })
                .collect();
            out.entry(target).or_default().insert(
                metric,
                Normalised {
                    normalised,
                    towns: used,
                },
            );
        }
    }
    out
}

/// Results collected one at a time, with the running SR and ATF a progress bar shows; the
/// summary of all of them on demand.
#[derive(Clone, Debug, Default)]
pub struct Summarizer {
    results: Vec<EpisodeResult>,
    groups: Vec<Option<String>>,
    successes: u64,
    tracked: u64,
}

impl Summarizer {
    pub fn push(&mut self, result: EpisodeResult, group: Option<String>) {
        self.successes += u64::from(result.success);
        self.tracked += u64::from(result.tracked_steps);
        self.results.push(result);
        self.groups.push(group);
    }

    pub fn len(&self) -> usize {
        self.results.len()
    }

    pub fn is_empty(&self) -> bool {
        self.results.is_empty()
    }

    /// Success rate so far, a fraction (0 before the first episode).
    pub fn sr(&self) -> f64 {
        self.mean(self.successes)
    }

    /// Average tracked frames so far (0 before the first episode).
    pub fn atf(&self) -> f64 {
        self.mean(self.tracked)
    }

    fn mean(&self, total: u64) -> f64 {
        if self.results.is_empty() {
            0.0
        } else {
            total as f64 / self.results.len() as f64
        }
    }

    pub fn summary(&self) -> Summary {
        summarize(&self.results, &self.groups)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scoring::DistanceCategory;

    fn result(town: &str, target: TargetType, tracked: u32, success: bool) -> EpisodeResult {
        EpisodeResult::finished(town, target, DistanceCategory::Far, tracked, success)
    }

    #[test]
    fn groups_are_keyed_as_the_tables_read_them() {
        let rs = [
            result("Town02", TargetType::Vehicle, 500, true),
            result("Town05", TargetType::Pedestrian, 100, false),
            result("Town05", TargetType::Pedestrian, 300, true),
        ];
        let s = summarize(&rs, &[]);
        assert_eq!(s.overall.episodes, 3);
        assert_eq!(s.by_cell["pedestrian/far"].successes, 1);
        assert_eq!(s.by_town_cell["Town05"]["pedestrian/far"].episodes, 2);
        assert_eq!(s.by_town["Town02"].atf, 500.0);
        assert!(s.by_group.is_empty() && s.prompt_sensitivity.is_none());
        let json = serde_json::to_value(&s).unwrap();
        for key in [
            "overall",
            "by_target",
            "by_distance",
            "intervals",
            "measures",
            "by_speed",
        ] {
            assert!(json.get(key).is_some(), "{key} missing");
        }
        assert!(json.get("by_group").is_none());
    }

    #[test]
    fn the_running_tally_is_the_summarys_overall() {
        let mut s = Summarizer::default();
        assert_eq!((s.sr(), s.atf()), (0.0, 0.0));
        for (tracked, success) in [(500, true), (120, false), (499, true)] {
            s.push(
                result("Town02", TargetType::Vehicle, tracked, success),
                None,
            );
        }
        let overall = s.summary().overall;
        assert_eq!((s.sr(), s.atf()), (overall.sr, overall.atf));
        assert_eq!(s.len(), 3);
    }

    /// Town A: vehicle ATF verb 100, object 200, distance 400 -> 1, 2, 4. Town B: 300, 300,
    /// 150 -> 2, 2, 1. Means 1.5, 2, 2.5. Town C lacks a group; town D's lowest is 0.
    #[test]
    fn prompt_sensitivity_normalises_within_each_town() {
        let mut rs = Vec::new();
        let mut gs = Vec::new();
        let rows = [
            ("A", [100, 200, 400]),
            ("B", [300, 300, 150]),
            ("D", [0, 300, 150]),
        ];
        for (town, atfs) in rows {
            for (g, atf) in SUBSTITUTION_GROUPS.iter().zip(atfs) {
                rs.push(result(town, TargetType::Vehicle, atf, atf == 500));
                gs.push(Some(g.to_string()));
            }
        }
        rs.push(result("C", TargetType::Vehicle, 300, false));
        gs.push(Some("verb".into()));
        let s = summarize(&rs, &gs);
        let atf = &s.prompt_sensitivity.as_ref().unwrap()["vehicle"]["atf"];
        assert_eq!(atf.towns, ["A", "B"]);
        assert_eq!(atf.normalised["verb"], Some(1.5));
        assert_eq!(atf.normalised["object"], Some(2.0));
        assert_eq!(atf.normalised["distance"], Some(2.5));
        // No town has a success: SR cannot be normalised anywhere.
        let sr = &s.prompt_sensitivity.as_ref().unwrap()["vehicle"]["sr"];
        assert!(sr.towns.is_empty() && sr.normalised["verb"].is_none());
        assert_eq!(s.by_group["verb/vehicle"].episodes, 4);
        let pedestrian = &s.prompt_sensitivity.as_ref().unwrap()["pedestrian"]["atf"];
        assert!(pedestrian.towns.is_empty());
    }
}
