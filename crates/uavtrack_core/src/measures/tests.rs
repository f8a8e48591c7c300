//! Hand-checked cases of each measure, the bins and the slices.
use super::*;
use crate::actors::Motion;
use crate::actors::{sample_pedestrian_attributes, sample_vehicle_attributes, ActorKind};
use crate::geometry::Vec3;
use crate::rng::Rng;

fn step(tracked: bool, distance: f32) -> StepScore {
    StepScore {
        valid_control: true,
        in_fov: tracked,
        visible_fraction: if tracked { 1.0 } else { 0.0 },
        distance,
        in_range: true,
        tracked,
        consecutive_misses: 0,
    }
}

fn accumulator(target: TargetType, distance: DistanceCategory) -> MeasureAccumulator {
    MeasureAccumulator::new(
        target,
        distance,
        &CameraModel::default(),
        Lookalikes::default(),
    )
}

#[test]
fn band_share_and_mean_distance_of_a_known_sequence() {
    // "At a long distance" for a vehicle: the band is [35, 40] m.
    let mut m = accumulator(TargetType::Vehicle, DistanceCategory::Far);
    assert_eq!(m.band(), (35.0, 40.0));
    for d in [36.0, 38.0, 30.0, 40.0, 20.0, 35.0] {
        m.record(&step(true, d), None, 0.0, 0.2);
    }
    // Untracked steps count for neither, whatever their distance.
    m.record(&step(false, 37.0), None, 0.0, 0.2);
    m.record(&step(false, 10.0), None, 0.0, 0.2);
    let r = m.measures();
    // In band: 36, 38, 40 and 35 (both ends inside); out: 30 and 20.
    assert_eq!(r.in_band_share, Some(4.0 / 6.0));
    assert!((r.mean_tracked_distance.unwrap() - 199.0 / 6.0).abs() < 1e-9);
    // A pedestrian's suitable band is (10, 15]: 10 itself is the close bound, inside too.
    let mut p = accumulator(TargetType::Pedestrian, DistanceCategory::Suitable);
    assert_eq!(p.band(), (10.0, 15.0));
    for d in [9.9, 10.0, 12.0, 15.1] {
        p.record(&step(true, d), None, 0.0, 0.2);
    }
    assert_eq!(p.measures().in_band_share, Some(0.5));
}

#[test]
fn no_tracked_step_gives_nulls_not_nan() {
    let mut m = accumulator(TargetType::Pedestrian, DistanceCategory::Close);
    m.record(&step(false, 5.0), Some([0.0, 0.0, 10.0, 10.0]), 0.3, 0.2);
    let r = m.measures();
    assert_eq!(r.mean_tracked_distance, None);
    assert_eq!(r.in_band_share, None);
    assert_eq!((r.target_px_height, r.target_px_width), (None, None));
    assert!((r.target_mean_speed.unwrap() - 1.5).abs() < 1e-6);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"in_band_share\":null"), "{json}");
    assert!(!json.contains("NaN"));
    // No step at all: no speed either.
    assert_eq!(
        accumulator(TargetType::Vehicle, DistanceCategory::Close)
            .measures()
            .target_mean_speed,
        None
    );
}

#[test]
fn mean_speed_is_path_over_time() {
    let mut m = accumulator(TargetType::Vehicle, DistanceCategory::Close);
    for moved in [2.0, 2.0, 2.0, 0.0] {
        m.record(&step(true, 10.0), None, moved, 0.2);
    }
    // A step cut short by a collision lasts fewer ticks.
    m.record(&step(false, 10.0), None, 0.4, 0.08);
    let v = m.measures().target_mean_speed.unwrap();
    assert!((v - 6.4 / 0.88).abs() < 1e-6, "{v}");
}

#[test]
fn speed_bins_per_target_type() {
    use TargetType::*;
    assert_eq!(speed_bins(Vehicle), ["<6", "6-8", "8-10", ">=10"]);
    assert_eq!(speed_bins(Pedestrian), ["<1.2", "1.2-1.4", ">=1.4"]);
    let v: Vec<String> = [0.0, 5.99, 6.0, 7.9, 8.0, 9.99, 10.0, 30.0]
        .iter()
        .map(|&s| speed_bin(Vehicle, s))
        .collect();
    assert_eq!(
        v,
        ["<6", "<6", "6-8", "6-8", "8-10", "8-10", ">=10", ">=10"]
    );
    assert_eq!(speed_bin(Pedestrian, 1.19), "<1.2");
    assert_eq!(speed_bin(Pedestrian, 1.2), "1.2-1.4");
    assert_eq!(speed_bin(Pedestrian, 1.4), ">=1.4");
}

fn actor(kind: ActorKind, x: f32, y: f32, half: Vec3) -> Actor {
    let mut rng = Rng::new(3);
    let mut attrs = if kind == ActorKind::Pedestrian {
        sample_pedestrian_attributes(&mut rng)
    } else {
        sample_vehicle_attributes(&mut rng)
    };
    attrs.kind = kind;
    attrs.color = [220, 20, 20];
    Actor {
        attrs,
        pose: Pose4::new(x, y, half.z, 0.0),
        velocity: Vec3::ZERO,
        half,
        motion: Motion::Parked,
    }
}

fn open_ground() -> StaticScene {
    StaticScene::build(&[], &[], [-300.0, -300.0, 300.0, 300.0])
}

#[test]
fn pixel_size_of_a_known_pose_is_focal_times_size_over_distance() {
    // A level camera 20 m behind a 0.2 x 0.5 x 1.8 m box, at the box's centre height.
    let camera = CameraModel {
        pitch_deg: 0.0,
        ..CameraModel::default()
    };
    let half = Vec3::new(0.1, 0.25, 0.9);
    let t = actor(ActorKind::Pedestrian, 20.0, 0.0, half);
    let uav = Pose4::new(0.0, 0.0, 0.9 + 0.5, 0.0);
    let bbox = crate::visibility::projected_bbox(&camera, &uav, &t).unwrap();
    let mut m = MeasureAccumulator::new(
        TargetType::Pedestrian,
        DistanceCategory::Far,
        &camera,
        Lookalikes::default(),
    );
    m.record(&step(true, 20.0), Some(bbox), 0.0, 0.2);
    m.record(&step(true, 20.0), Some(bbox), 0.0, 0.2);
    let r = m.measures();
    // focal 165.685 native px, 224 / 800 to the policy frame.
    let f = camera.focal() * 224.0 / 800.0;
    let (h, w) = (f * 1.8 / 20.0, f * 0.5 / 20.0);
    assert!((f64::from(h) - r.target_px_height.unwrap()).abs() < 0.01 * f64::from(h));
    assert!((f64::from(w) - r.target_px_width.unwrap()).abs() < 0.01 * f64::from(w));
    // About 4.2 x 1.2 px: a pedestrian at 20 m is a few pixels of the policy frame.
    assert!((r.target_px_height.unwrap() - 4.17).abs() < 0.05);
}

#[test]
fn lookalikes_count_the_same_phrase_and_what_the_start_pose_sees() {
    let car = Vec3::new(2.2, 0.9, 0.75);
    let mut actors = vec![
        actor(ActorKind::Car, 15.0, 0.0, car),  // the target, a red car
        actor(ActorKind::Car, 25.0, 6.0, car),  // red, ahead: visible
        actor(ActorKind::Car, -20.0, 0.0, car), // red, behind the camera
        actor(ActorKind::Car, 25.0, -6.0, car), // blue, ahead
        actor(ActorKind::Bicycle, 20.0, 3.0, Vec3::new(0.9, 0.3, 0.875)), // red bicycle
        actor(ActorKind::Pedestrian, 18.0, -3.0, Vec3::new(0.2, 0.3, 0.9)),
    ];
    actors[3].attrs.color = [30, 60, 200];
    assert_eq!(actors[0].attrs.phrase(), "red vehicle");
    assert_eq!(actors[4].attrs.phrase(), "red bicycle");
    let cam = CameraModel::default();
    let uav = Pose4::new(0.0, 0.0, 3.0, 0.0);
    let scene = open_ground();
    let n = count_lookalikes(&cam, &uav, &scene, &actors, 0, "red vehicle");
    assert_eq!(
        n,
        Lookalikes {
            in_scene: 2,
            visible: 1
        }
    );
    // A plain "vehicle" makes every other vehicle one: the three cars and the bicycle.
    let n = count_lookalikes(&cam, &uav, &scene, &actors, 0, "vehicle");
    assert_eq!(
        n,
        Lookalikes {
            in_scene: 4,
            visible: 3
        }
    );
    // Hidden behind a wall, the red car ahead is no longer visible at the start.
    let wall = crate::town::Building {
        center: [21.0, 6.0, 5.0],
        half: [0.5, 4.0, 5.0],
        color: [0, 0, 0],
    };
    let walled = StaticScene::build(&[wall], &[], [-300.0, -300.0, 300.0, 300.0]);
    let n = count_lookalikes(&cam, &uav, &walled, &actors, 0, "red vehicle");
    assert_eq!(
        n,
        Lookalikes {
            in_scene: 2,
            visible: 0
        }
    );
}

fn result(target_type: TargetType, success: bool, measures: Measures) -> EpisodeResult {
    let tracked = if success { 500 } else { 0 };
    EpisodeResult {
        measures,
        ..EpisodeResult::finished(
            "Town02",
            target_type,
            DistanceCategory::Far,
            tracked,
            success,
        )
    }
}

#[test]
fn slices_skip_nulls_and_split_by_speed_and_lookalikes() {
    let m = |d: Option<f64>, speed: f64, look: u32, vis: u32| Measures {
        mean_tracked_distance: d,
        in_band_share: d.map(|_| 0.5),
        target_px_height: d.map(|_| 4.0),
        target_px_width: d.map(|_| 2.0),
        target_mean_speed: Some(speed),
        lookalikes: Some(look),
        lookalikes_visible_at_start: Some(vis),
    };
    let rs = vec![
        result(TargetType::Vehicle, true, m(Some(30.0), 10.0, 0, 0)),
        result(TargetType::Vehicle, true, m(Some(36.0), 2.0, 2, 1)),
        result(TargetType::Vehicle, false, m(None, 12.0, 1, 0)),
        result(TargetType::Pedestrian, true, m(Some(12.0), 1.3, 0, 0)),
        // Written before the measures: every field null.
        result(TargetType::Pedestrian, false, Measures::default()),
    ];
    let s = slices(&rs);
    let veh = &s.measures.by_cell["vehicle/far"];
    assert_eq!((veh.episodes, veh.tracked_episodes), (3, 2));
    assert_eq!(veh.mean_tracked_distance, Some(33.0));
    assert_eq!(veh.target_mean_speed, Some(8.0));
    assert_eq!(veh.lookalikes, Some(1.0));
    assert!((veh.with_lookalikes.unwrap() - 2.0 / 3.0).abs() < 1e-12);
    let ped = &s.measures.by_cell["pedestrian/far"];
    assert_eq!((ped.episodes, ped.lookalikes), (2, Some(0.0)));
    assert_eq!(s.measures.overall.episodes, 5);
    let keys: Vec<&str> = s.by_speed.keys().map(String::as_str).collect();
    assert_eq!(keys, ["pedestrian/1.2-1.4", "vehicle/<6", "vehicle/>=10"]);
    let fast = &s.by_speed["vehicle/>=10"];
    assert_eq!((fast.episodes, fast.sr), (2, 0.5));
    assert_eq!(s.by_lookalikes["vehicle/any"].episodes, 2);
    assert_eq!(s.by_lookalikes["vehicle/none"].sr, 1.0);
    assert_eq!(s.by_lookalikes["pedestrian/none"].episodes, 1);
    assert_eq!(s.by_lookalikes_visible["vehicle/none"].episodes, 2);
    assert_eq!(s.by_lookalikes_visible["vehicle/any"].successes, 1);
    let json = serde_json::to_string(&s).unwrap();
    assert!(
        !json.contains("NaN") && json.contains("\"speed_bins\""),
        "{json}"
    );
}

#[test]
fn old_results_load_with_null_measures() {
    let old = r#"{"town":"Town02","seed":1,"target_type":"vehicle","distance":"close",
        "instruction":"","steps":3,"tracked_steps":2,"success":false,"termination":"lost",
        "collision":false,"invalid_controls":0,"key":"seen/00001"}"#;
    let r: EpisodeResult = serde_json::from_str(old).unwrap();
    assert_eq!(r.measures, Measures::default());
    let back = serde_json::to_string(&r).unwrap();
    assert!(back.contains("\"lookalikes\":null"), "{back}");
}
