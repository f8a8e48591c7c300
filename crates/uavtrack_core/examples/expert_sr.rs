//! Prints expert / hover SR and ATF per cell of the seen and unseen suites, with the failing
//! episodes: `cargo run --release --example expert_sr -- 20 expert [strict]`.

use uavtrack_core::protocol::Protocol;
use uavtrack_core::runner::{run_episodes, BuiltinPolicy};
use uavtrack_core::scoring::aggregate;
use uavtrack_core::suite::{Cell, SuiteGrid};
use uavtrack_core::town::{SEEN_TOWNS, UNSEEN_TOWNS};
use uavtrack_core::world::WorldConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: u32 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let policy = BuiltinPolicy::parse(args.get(2).map(String::as_str).unwrap_or("expert")).unwrap();
    let protocol = Protocol::preset(args.get(3).map(String::as_str).unwrap_or("default")).unwrap();
    let config = WorldConfig::default();
    for (suite, towns) in [("seen", &SEEN_TOWNS[..]), ("unseen", &UNSEEN_TOWNS[..])] {
        let grid = SuiteGrid {
            suite: suite.into(),
            towns: towns.iter().map(|t| t.to_string()).collect(),
            cells: Cell::standard(),
            episodes_per_cell: n,
            seed: 0,
            protocol,
        };
        for (c, cell) in grid.cells.iter().enumerate() {
            let episodes = grid.build(|s| s.cell == c, 0).unwrap();
            let specs: Vec<_> = episodes.iter().map(|e| e.spec.clone()).collect();
            let t0 = std::time::Instant::now();
            let rs = run_episodes(&specs, policy, &config, 0).unwrap();
            let a = aggregate(&rs);
            let fails: Vec<String> = rs
                .iter()
                .filter(|r| !r.success)
                .map(|r| {
                    let t = r.termination.as_str();
                    format!("{}:{}:{t}@{}", r.town, r.seed, r.steps)
                })
                .collect();
            let contact = rs.iter().filter(|r| r.collision).count();
            println!(
                "{suite:6} {:16} SR {:.2} ATF {:6.1} contact {contact} ({:.1}s) {}",
                cell.label,
                a.sr,
                a.atf,
                t0.elapsed().as_secs_f32(),
                fails.join(" ")
            );
        }
    }
}
