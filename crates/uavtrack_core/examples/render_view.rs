//! Writes a PPM of an episode's start view: `cargo run --release --example render_view -- Town05 3 vehicle out.ppm [native]`.

use std::io::Write;
use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::render::RenderOptions;
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::world::{World, WorldConfig};

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let tt = if a[3] == "vehicle" {
        TargetType::Vehicle
    } else {
        TargetType::Pedestrian
    };
    let mut spec = EpisodeSpec::sample(
        &a[1],
        a[2].parse().unwrap(),
        tt,
        DistanceCategory::Suitable,
        &Protocol::default(),
    )
    .unwrap();
    if let Some(alt) = a.get(6) {
        spec.weather.sun_altitude_angle = alt.parse().unwrap();
    }
    let w = World::new(spec, WorldConfig::default()).unwrap();
    let native = a.get(5).map(|s| s == "native").unwrap_or(false);
    let opts = RenderOptions {
        native,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let n = 200;
    let mut f = w.render(&opts);
    for _ in 0..n {
        f = w.render(&opts);
    }
    eprintln!(
        "{:.3} ms/frame; target pixels {}; weather {:?}",
        t0.elapsed().as_secs_f64() * 1e3 / n as f64,
        f.pixels_of(w.spec.target),
        w.spec.weather
    );
    let mut out = std::fs::File::create(&a[4]).unwrap();
    write!(out, "P6\n{} {}\n255\n", f.width, f.height).unwrap();
    out.write_all(&f.rgb).unwrap();
}
