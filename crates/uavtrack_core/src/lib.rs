//! uavtrack_core: the kinematic city, the UAV, the camera model, visibility, scoring and the
//! privileged expert of the uavtrack benchmark. No Python here; the binding crate wraps it.

pub mod actors;
pub mod colors;
pub mod episode;
pub mod error;
pub mod expert;
pub mod feed;
pub mod geometry;
pub mod instructions;
pub mod intervals;
pub mod measures;
pub mod protocol;
pub mod recording;
pub mod render;
pub mod rng;
pub mod runner;
pub mod scene;
pub mod scoring;
pub mod servo;
pub mod suite;
pub mod summary;
pub mod town;
pub mod uav;
pub mod visibility;
pub mod world;

pub use error::{CoreError, Result};
