//! Renders of hand-made scenes with known answers.
use super::*;
use crate::actors::{sample_vehicle_attributes, Motion};
use crate::rng::Rng;

fn red_box_actor(x: f32, y: f32) -> Actor {
    let mut attrs = sample_vehicle_attributes(&mut Rng::new(1));
    attrs.kind = crate::actors::ActorKind::Car;
    attrs.color = [220, 20, 20];
    Actor {
        attrs,
        pose: Pose4::new(x, y, 0.75, 0.0),
        velocity: Vec3::ZERO,
        half: Vec3::new(2.2, 0.9, 0.75),
        motion: Motion::Parked,
    }
}

fn noon() -> Weather {
    Weather {
        sun_altitude_angle: 70.0,
        fog_density: 0.0,
        precipitation: 0.0,
        cloudiness: 0.0,
        ..Weather::default()
    }
}

fn scene_with<'a>(mesh: &'a StaticMesh, actors: &'a [Actor], w: &'a Weather) -> Scene<'a> {
    Scene {
        mesh,
        bounds: [-200.0, -200.0, 200.0, 200.0],
        actors,
        weather: w,
        overlay: None,
        frame_seed: 0,
    }
}

fn wall_mesh() -> StaticMesh {
    let mut m = Mesh::default();
    // A grey wall between x = 10 and 12, 20 m wide, 10 m tall.
    m.cuboid(
        &Pose4::default(),
        Vec3::new(11.0, 0.0, 5.0),
        Vec3::new(1.0, 10.0, 5.0),
        [0.5, 0.5, 0.5],
        0,
        0,
        false,
    );
    StaticMesh::from_mesh(m, [-200.0, -200.0, 200.0, 200.0])
}

#[test]
fn red_box_ahead_is_centred_red_and_at_its_depth() {
    let cam = CameraModel::default();
    let empty = StaticMesh::from_mesh(Mesh::default(), [-200.0, -200.0, 200.0, 200.0]);
    let w = noon();
    // Put the box where the optical axis meets the ground 15 m ahead.
    let uav = Pose4::new(0.0, 0.0, 4.5, 0.0);
    let cp = cam.pose(&uav);
    let hit = cp.origin.z / 15f32.to_radians().tan();
    let actors = [red_box_actor(hit, 0.0)];
    let f = render_camera(
        &scene_with(&empty, &actors, &w),
        &cam,
        &uav,
        &RenderOptions::default(),
    );
    assert_eq!((f.width, f.height), (224, 224));
    let centre = 112 * 224 + 112;
    assert_eq!(f.ids[centre], 1, "the box covers the image centre");
    let px = &f.rgb[3 * centre..3 * centre + 3];
    assert!(
        px[0] > 2 * px[1] && px[0] > 2 * px[2] && px[0] > 60,
        "red: {px:?}"
    );
    // Depth at the centre is the distance along the optical axis to the box's near face.
    let axis = cp.camera_to_world(Vec3::new(0.0, 0.0, 1.0)) - cp.origin;
    let near_face = hit - 2.2;
    let expect = (near_face - cp.origin.x) / axis.x;
    assert!(
        (f.depth[centre] - expect).abs() < 0.35,
        "{} vs {expect}",
        f.depth[centre]
    );
    // The id buffer agrees with the projection of the box's corners.
    let bb = crate::visibility::projected_bbox(&cam, &uav, &actors[0]).unwrap();
    let (s, (_, oy)) = (cam.letterbox_scale(), cam.letterbox_offset());
    for (k, id) in f.ids.iter().enumerate() {
        if *id == 1 {
            let (x, y) = ((k % 224) as f32 + 0.5, (k / 224) as f32 + 0.5);
            assert!(
                x >= bb[0] * s - 1.0 && x <= bb[2] * s + 1.0,
                "{x} outside {bb:?}"
            );
            assert!(y >= bb[1] * s + oy - 1.0 && y <= bb[3] * s + oy + 1.0);
        }
    }
}

#[test]
fn letterbox_padding_is_exactly_zero() {
    let mesh = wall_mesh();
    let w = noon();
    let f = render_camera(
        &scene_with(&mesh, &[], &w),
        &CameraModel::default(),
        &Pose4::new(0.0, 0.0, 5.0, 0.0),
        &RenderOptions::default(),
    );
    let row = 224 * 3;
    assert!(f.rgb[..28 * row].iter().all(|&v| v == 0));
    assert!(f.rgb[196 * row..].iter().all(|&v| v == 0));
    assert!(f.rgb[28 * row..196 * row].iter().any(|&v| v != 0));
}

#[test]
fn box_behind_a_wall_is_absent() {
    let mesh = wall_mesh();
    let w = noon();
    let actors = [red_box_actor(20.0, 0.0)];
    let uav = Pose4::new(0.0, 0.0, 3.0, 0.0);
    let f = render_camera(
        &scene_with(&mesh, &actors, &w),
        &CameraModel::default(),
        &uav,
        &RenderOptions {
            native: true,
            ..Default::default()
        },
    );
    assert_eq!(f.pixels_of(0), 0);
    let open = [red_box_actor(20.0, 25.0)];
    let g = render_camera(
        &scene_with(&mesh, &open, &w),
        &CameraModel::default(),
        &uav,
        &RenderOptions {
            native: true,
            ..Default::default()
        },
    );
    assert!(g.pixels_of(0) > 50);
}

#[test]
fn night_is_darker_than_noon_and_renders_are_deterministic() {
    let mesh = wall_mesh();
    let actors = [red_box_actor(8.0, 3.0)];
    let uav = Pose4::new(0.0, 0.0, 5.0, 0.2);
    let mean = |w: &Weather| {
        let f = render_camera(
            &scene_with(&mesh, &actors, w),
            &CameraModel::default(),
            &uav,
            &RenderOptions::default(),
        );
        f.rgb.iter().map(|&v| v as f64).sum::<f64>() / f.rgb.len() as f64
    };
    let night = Weather {
        sun_altitude_angle: -5.0,
        ..noon()
    };
    assert!(
        mean(&night) < 0.5 * mean(&noon()),
        "{} vs {}",
        mean(&night),
        mean(&noon())
    );
    let rainy = Weather {
        precipitation: 40.0,
        fog_density: 30.0,
        fog_distance: 100.0,
        ..noon()
    };
    let a = render_camera(
        &scene_with(&mesh, &actors, &rainy),
        &CameraModel::default(),
        &uav,
        &RenderOptions::default(),
    );
    let b = render_camera(
        &scene_with(&mesh, &actors, &rainy),
        &CameraModel::default(),
        &uav,
        &RenderOptions {
            bands: 3,
            ..Default::default()
        },
    );
    assert_eq!(a, b, "same inputs, same image, whatever the band count");
}

#[test]
fn antialiasing_keeps_the_frame_size() {
    let mesh = wall_mesh();
    let w = noon();
    let f = render_camera(
        &scene_with(&mesh, &[], &w),
        &CameraModel::default(),
        &Pose4::new(0.0, 0.0, 5.0, 0.0),
        &RenderOptions {
            antialias: true,
            ..Default::default()
        },
    );
    assert_eq!((f.width, f.height, f.rgb.len()), (224, 224, 224 * 224 * 3));
}

#[test]
fn a_reused_frame_equals_a_fresh_one() {
    let mesh = wall_mesh();
    let w = noon();
    let cam = CameraModel::default();
    let opts = RenderOptions::default();
    let (a, b) = ([red_box_actor(8.0, 0.0)], [red_box_actor(6.0, -3.0)]);
    let mut reused = Frame::default();
    render_camera_into(
        &scene_with(&mesh, &a, &w),
        &cam,
        &Pose4::new(0.0, 0.0, 5.0, 0.0),
        &opts,
        &mut reused,
    );
    render_camera_into(
        &scene_with(&mesh, &b, &w),
        &cam,
        &Pose4::new(1.0, 2.0, 3.0, 0.3),
        &opts,
        &mut reused,
    );
    let fresh = render_camera(
        &scene_with(&mesh, &b, &w),
        &cam,
        &Pose4::new(1.0, 2.0, 3.0, 0.3),
        &opts,
    );
    assert_eq!(reused, fresh);
}

#[test]
fn weather_tables_from_the_cache_equal_fresh_ones() {
    let mesh = wall_mesh();
    let actors = [red_box_actor(30.0, 3.0)];
    let uav = Pose4::new(0.0, 0.0, 5.0, 0.2);
    let foggy = |k: usize| Weather {
        fog_density: 5.0 * k as f32,
        fog_distance: 40.0,
        precipitation: 4.0 * k as f32,
        ..noon()
    };
    let draw = |w: &Weather| {
        render_camera(
            &scene_with(&mesh, &actors, w),
            &CameraModel::default(),
            &uav,
            &RenderOptions::default(),
        )
    };
    // Built fresh, found in the cache, then built again after other weathers pushed it out.
    let first = draw(&foggy(1));
    assert_eq!(draw(&foggy(1)), first);
    let other = draw(&foggy(2));
    assert_ne!(other, first, "tables are per weather");
    for k in 2..light::TABLES_KEPT + 4 {
        draw(&foggy(k));
    }
    assert_eq!(draw(&foggy(1)), first);
    assert_eq!(draw(&foggy(2)), other);
}

#[test]
fn the_sun_shows_only_where_the_camera_faces_it() {
    let empty = StaticMesh::from_mesh(Mesh::default(), [-200.0, -200.0, 200.0, 200.0]);
    let w = Weather {
        sun_altitude_angle: 20.0,
        sun_azimuth_angle: 40.0,
        ..noon()
    };
    let sunlit = |yaw_deg: f32| {
        let f = render_camera(
            &scene_with(&empty, &[], &w),
            &CameraModel::default(),
            &Pose4::new(0.0, 0.0, 5.0, yaw_deg.to_radians()),
            &RenderOptions::default(),
        );
        f.rgb
            .chunks_exact(3)
            .filter(|p| p[0] >= 250 && p[1] >= 235)
            .count()
    };
    assert!(sunlit(40.0) > 0, "facing the sun, its disc shows");
    assert!(
        sunlit(70.0) > 0,
        "the sun off the axis but in view still shows"
    );
    assert_eq!(sunlit(220.0), 0, "with the sun behind, no pixel is the sun");
}

#[test]
fn solo_coverage_in_a_reused_frame_equals_a_fresh_one() {
    let cam = CameraModel::default();
    let uav = Pose4::new(0.0, 0.0, 4.5, 0.0);
    let near = red_box_actor(12.0, 0.0);
    let far = red_box_actor(30.0, 2.0);
    let policy = RenderOptions::default();
    let native = RenderOptions {
        native: true,
        ..RenderOptions::default()
    };
    let mut scratch = Frame::default();
    // Sizes and contents change between calls; each count must equal a fresh frame's.
    for (actor, opts) in [
        (&near, &native),
        (&far, &policy),
        (&near, &policy),
        (&far, &native),
    ] {
        let fresh = solo_coverage(actor, 0, &cam, &uav, opts, &mut Frame::default());
        let reused = solo_coverage(actor, 0, &cam, &uav, opts, &mut scratch);
        assert!(fresh > 0);
        assert_eq!(reused, fresh);
    }
}
