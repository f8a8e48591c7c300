//! The procedural towns' character: road classes and each town's style, after CARLA's
//! namesakes (block sizes, road classes, setbacks, building heights, street furniture).

use super::ALL_TOWNS;
use crate::error::{CoreError, Result};
use serde::Serialize;

/// What a road is for; sets its lanes, width and speed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RoadClass {
    Local,
    Arterial,
    Highway,
    Rural,
}

impl RoadClass {
    pub(super) fn lanes_per_dir(self) -> u8 {
        match self {
            RoadClass::Local | RoadClass::Rural => 1,
            RoadClass::Arterial => 2,
            RoadClass::Highway => 3,
        }
    }
    pub(super) fn lane_width(self) -> f32 {
        match self {
            RoadClass::Rural => 3.0,
            RoadClass::Local => 3.4,
            RoadClass::Arterial => 3.5,
            RoadClass::Highway => 3.75,
        }
    }
    /// Speed range (m/s) of vehicles on this class.
    pub fn speed_range(self) -> (f32, f32) {
        match self {
            RoadClass::Rural => (7.0, 10.0),
            RoadClass::Local => (8.0, 11.0),
            RoadClass::Arterial => (10.0, 14.0),
            RoadClass::Highway => (20.0, 26.0),
        }
    }
    pub fn walkable(self) -> bool {
        self != RoadClass::Highway
    }
}

/// The parameters that give a town its character.
#[derive(Clone, Debug, Serialize)]
pub struct TownStyle {
    pub nodes_x: usize,
    pub nodes_y: usize,
    pub block_x: (f32, f32),
    pub block_y: (f32, f32),
    pub inner: RoadClass,
    /// Class of the middle roads (a downtown's arterials).
    pub main: RoadClass,
    /// Class of the border ring (a highway loop where CARLA's namesake has one).
    pub ring: RoadClass,
    pub sidewalk: f32,
    pub setback: (f32, f32),
    pub lot_frontage: (f32, f32),
    pub building_height: (f32, f32),
    /// Exponent > 1 skews heights low with a few towers.
    pub height_skew: f32,
    pub building_density: f32,
    pub tree_spacing: Option<f32>,
    pub pole_spacing: f32,
    /// Trees scattered inside blocks (rural parts).
    pub field_trees: usize,
}

/// The styles of the eight towns, after the character of CARLA's namesakes.
pub fn town_style(name: &str) -> Result<TownStyle> {
    use RoadClass::*;
    let s = |nodes: (usize, usize),
             bx: (f32, f32),
             by: (f32, f32),
             (inner, main, ring): (RoadClass, RoadClass, RoadClass),
             sidewalk: f32,
             heights: (f32, f32, f32),
             density: f32,
             trees: Option<f32>,
             field_trees: usize| TownStyle {
        nodes_x: nodes.0,
        nodes_y: nodes.1,
        block_x: bx,
        block_y: by,
        inner,
        main,
        ring,
        sidewalk,
        setback: (1.0, 4.0),
        lot_frontage: (12.0, 24.0),
        building_height: (heights.0, heights.1),
        height_skew: heights.2,
        building_density: density,
        tree_spacing: trees,
        pole_spacing: 24.0,
        field_trees,
    };
    Ok(match name {
        // Small grid town with low houses.
        "Town01" => s(
            (5, 4),
            (70.0, 90.0),
            (70.0, 90.0),
            (Local, Local, Local),
            2.5,
            (5.0, 14.0, 1.5),
            0.8,
            Some(22.0),
            0,
        ),
        // The smallest: tight blocks, narrow streets.
        "Town02" => s(
            (4, 4),
            (50.0, 65.0),
            (50.0, 65.0),
            (Local, Local, Local),
            2.0,
            (4.0, 11.0, 1.2),
            0.85,
            Some(20.0),
            0,
        ),
        // Large dense downtown with arterials and towers.
        "Town03" => s(
            (5, 5),
            (65.0, 90.0),
            (65.0, 90.0),
            (Local, Arterial, Arterial),
            3.0,
            (8.0, 50.0, 2.2),
            0.9,
            Some(26.0),
            0,
        ),
        // A small town inside a highway loop.
        "Town04" => s(
            (4, 4),
            (85.0, 110.0),
            (85.0, 110.0),
            (Local, Local, Highway),
            2.5,
            (5.0, 20.0, 1.6),
            0.6,
            Some(24.0),
            20,
        ),
        // Multi-lane avenues everywhere.
        "Town05" => s(
            (5, 5),
            (70.0, 90.0),
            (70.0, 90.0),
            (Arterial, Arterial, Arterial),
            3.0,
            (10.0, 35.0, 1.5),
            0.85,
            Some(24.0),
            0,
        ),
        // Long straight highways with sparse development.
        "Town06" => s(
            (4, 3),
            (140.0, 190.0),
            (90.0, 120.0),
            (Arterial, Arterial, Highway),
            2.5,
            (5.0, 15.0, 1.3),
            0.4,
            Some(30.0),
            30,
        ),
        // Rural village: narrow irregular roads, barns, many trees.
        "Town07" => s(
            (5, 5),
            (40.0, 110.0),
            (40.0, 110.0),
            (Rural, Rural, Rural),
            2.0,
            (3.0, 9.0, 1.0),
            0.3,
            Some(12.0),
            120,
        ),
        // Dense modern downtown, wide sidewalks, tall buildings.
        "Town10HD" => s(
            (4, 4),
            (60.0, 80.0),
            (60.0, 80.0),
            (Arterial, Arterial, Arterial),
            4.0,
            (15.0, 70.0, 2.0),
            0.95,
            Some(18.0),
            0,
        ),
        _ => {
            return Err(CoreError::UnknownTown {
                name: name.to_string(),
                expected: ALL_TOWNS.join(", "),
            })
        }
    })
}
