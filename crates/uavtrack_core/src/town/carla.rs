//! The eight towns built from CARLA's road networks (`maps/TownXX.net.xml`, shipped inside the
//! core; MIT-licensed, `maps/LICENSE-CARLA.txt`): the roads and junctions are CARLA's, the
//! sidewalks, crossings, buildings and street furniture are derived here in each town's
//! style, deterministically per town.

use super::drive::DriveGraph;
use super::lots::{place_buildings, place_furniture};
use super::network::RoadNetwork;
use super::sidewalk::{sidewalks, Sidewalk};
use super::walk::walk_graph;
use super::{town_style, RoadClass, Town, WalkGraph};
use crate::error::{CoreError, Result};
use crate::rng::Rng;

/// CARLA's network of a town, as the core ships it.
pub fn network_xml(name: &str) -> Result<&'static str> {
    Ok(match name {
        "Town01" => include_str!("../../maps/Town01.net.xml"),
        "Town02" => include_str!("../../maps/Town02.net.xml"),
        "Town03" => include_str!("../../maps/Town03.net.xml"),
        "Town04" => include_str!("../../maps/Town04.net.xml"),
        "Town05" => include_str!("../../maps/Town05.net.xml"),
        "Town06" => include_str!("../../maps/Town06.net.xml"),
        "Town07" => include_str!("../../maps/Town07.net.xml"),
        "Town10HD" => include_str!("../../maps/Town10HD.net.xml"),
        _ => {
            return Err(CoreError::UnknownTown {
                name: name.to_string(),
                expected: super::ALL_TOWNS.join(", "),
            })
        }
    })
}

/// What a town built from CARLA's network has beyond the grid's fields.
pub struct NetworkRoads {
    pub net: RoadNetwork,
    /// The vehicles' lane graph, and which of its lanes never lead into a dead end.
    pub drive: DriveGraph,
    pub endless: Vec<bool>,
    pub sidewalks: Vec<Sidewalk>,
}

/// Room around the network's boundary (m), as the procedural towns have.
const MARGIN: f32 = 40.0;

/// Builds town `name` from CARLA's network: its roads, then the sidewalks, the walk graph,
/// the buildings and the street furniture in the town's style.
pub fn build(name: &str) -> Result<Town> {
    let style = town_style(name)?;
    let net = RoadNetwork::parse(network_xml(name)?)?;
    let drive = DriveGraph::new(&net, style.inner == RoadClass::Rural);
    let endless = drive.endless();
    let walks = sidewalks(&net, style.sidewalk);
    let walk: WalkGraph = walk_graph(&net, &walks);
    let mut rng = Rng::stream(0x7077_u64, name);
    let buildings = place_buildings(&mut rng, &net, &walks, &walk, &style);
    let obstacles = place_furniture(&mut rng, &net, &walks, &walk, &buildings, &style);
    let [x0, y0, x1, y1] = net.bounds;
    let bounds = [x0 - MARGIN, y0 - MARGIN, x1 + MARGIN, y1 + MARGIN];
    Ok(Town {
        walk,
        network: Some(NetworkRoads {
            net,
            drive,
            endless,
            sidewalks: walks,
        }),
        ..Town::without_grid(name.to_string(), style, buildings, obstacles, bounds)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::town::ALL_TOWNS;

    #[test]
    fn every_town_builds_from_its_network_the_same_each_time() {
        for name in ALL_TOWNS {
            let (a, b) = (build(name).unwrap(), build(name).unwrap());
            let roads = a.network.as_ref().expect("built from the network");
            assert_eq!(a.buildings.len(), b.buildings.len(), "{name}");
            assert!(a
                .buildings
                .iter()
                .zip(&b.buildings)
                .all(|(x, y)| x.center == y.center));
            assert!(
                !roads.drive.lanes.is_empty() && roads.endless.iter().any(|&e| e),
                "{name}"
            );
            // a town with sidewalks has a walk graph and buildings (highway towns too, by
            // their smaller streets)
            assert!(
                a.walk.nodes.len() > 50 && a.buildings.len() > 20,
                "{name}: {} walk nodes, {} buildings",
                a.walk.nodes.len(),
                a.buildings.len()
            );
            assert!(a.scene.collider_count() > a.buildings.len(), "{name}");
        }
        assert!(matches!(
            network_xml("Town99"),
            Err(CoreError::UnknownTown { .. })
        ));
    }
}
