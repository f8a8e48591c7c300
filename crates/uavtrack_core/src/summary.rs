//! The summary of a set of episode results, as `summary.json` and the tables read it: SR and
//! ATF with 95% intervals overall and per town, target type, distance, cell and town x cell,
//! plus the per-episode measures' slices. One schema, built here; the bindings serialise it.

use crate::intervals::{IntervalMethod, INTERVAL_METHOD};
use crate::measures::{slices, Slices};
use crate::scoring::{aggregate, aggregate_by, Aggregate, EpisodeResult};
use serde::Serialize;
use std::collections::BTreeMap;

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
    /// Keyed `"town/target/distance"`.
    pub by_town_cell: Groups,
    /// How the intervals are made.
    pub intervals: IntervalMethod,
    #[serde(flatten)]
    pub slices: Slices,
}

/// The summary of `results`.
pub fn summarize(results: &[EpisodeResult]) -> Summary {
    let cell = |r: &EpisodeResult| format!("{}/{}", r.target_type.as_str(), r.distance.as_str());
    Summary {
        overall: aggregate(results),
        by_town: aggregate_by(results, |r| r.town.clone()),
        by_target: aggregate_by(results, |r| r.target_type.as_str().to_string()),
        by_distance: aggregate_by(results, |r| r.distance.as_str().to_string()),
        by_cell: aggregate_by(results, cell),
        by_town_cell: aggregate_by(results, |r| format!("{}/{}", r.town, cell(r))),
        intervals: INTERVAL_METHOD,
        slices: slices(results),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actors::TargetType;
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
        let s = summarize(&rs);
        assert_eq!(s.overall.episodes, 3);
        assert_eq!(s.by_cell["pedestrian/far"].successes, 1);
        assert_eq!(s.by_town_cell["Town05/pedestrian/far"].episodes, 2);
        assert_eq!(s.by_town["Town02"].atf, 500.0);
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
    }
}
