//! The world feeds the per-episode measures: each one recomputed from the step outputs.

use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::instructions::is_plain;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::runner::BuiltinPolicy;
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::world::{World, WorldConfig};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[test]
fn episode_measures_agree_with_the_step_outputs() {
    let cases = [
        (
            "Town05",
            11,
            TargetType::Vehicle,
            DistanceCategory::Suitable,
        ),
        (
            "Town10HD",
            12,
            TargetType::Pedestrian,
            DistanceCategory::Far,
        ),
    ];
    for (town, seed, tt, d) in cases {
        let protocol = Protocol {
            generic_phrase: 0.0,
            ..Protocol::default()
        };
        let spec = EpisodeSpec::sample(town, seed, tt, d, &protocol).unwrap();
        let mut world = World::new(spec.clone(), WorldConfig::default()).unwrap();
        let (lo, hi) = world.measures.band();
        let (mut tracked, mut dist, mut in_band, mut px_h, mut px_w) = (0u32, 0.0, 0u32, 0.0, 0.0);
        let mut path = 0.0;
        let mut before = world.target().pose.position();
        for _ in 0..120 {
            if world.done() {
                break;
            }
            let chunk = BuiltinPolicy::Expert.act(&mut world);
            let out = world.step(&chunk).unwrap();
            let now = world.target().pose.position();
            path += f64::from((now - before).length());
            before = now;
            if out.score.tracked {
                tracked += 1;
                dist += f64::from(out.score.distance);
                in_band += u32::from(out.score.distance >= lo && out.score.distance <= hi);
                let b = out.bbox_policy.expect("a tracked target has a box");
                px_w += f64::from(b[2] - b[0]);
                px_h += f64::from(b[3] - b[1]);
            }
        }
        let r = world.result();
        let m = r.measures;
        assert!(
            tracked > 50,
            "{town}: the expert tracked only {tracked} steps"
        );
        let n = f64::from(tracked);
        assert!(close(m.mean_tracked_distance.unwrap(), dist / n, 1e-5));
        assert!(close(
            m.in_band_share.unwrap(),
            f64::from(in_band) / n,
            1e-9
        ));
        assert!(close(m.target_px_height.unwrap(), px_h / n, 1e-4), "{m:?}");
        assert!(close(m.target_px_width.unwrap(), px_w / n, 1e-4), "{m:?}");
        let seconds = f64::from(r.steps) * 0.2;
        assert!(close(m.target_mean_speed.unwrap(), path / seconds, 1e-4));
        // The policy frame is 224 px wide: the box fits in it.
        assert!(m.target_px_width.unwrap() > 0.0 && m.target_px_width.unwrap() <= 224.0);
        // The look-alikes are the other actors with the target's phrase.
        assert!(!is_plain(&spec.phrase));
        let same = world
            .actors
            .list
            .iter()
            .enumerate()
            .filter(|(j, a)| *j != spec.target && a.attrs.phrase() == spec.phrase)
            .count() as u32;
        assert_eq!(m.lookalikes, Some(same));
        assert!(m.lookalikes_visible_at_start.unwrap() <= same);
    }
}
