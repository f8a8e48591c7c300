//! uavtrack_core: the kinematic city, the UAV, the camera model, visibility, scoring and the
//! privileged expert of the uavtrack benchmark. No Python here; the binding crate wraps it.

pub mod actors;
pub mod colors;
pub mod error;
pub mod geometry;
pub mod rng;
pub mod scene;
pub mod scoring;
pub mod town;
pub mod visibility;

pub use error::{CoreError, Result};
