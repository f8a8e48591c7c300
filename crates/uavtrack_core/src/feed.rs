//! The policy's camera feed: the last four 224x224 frames (t-3 .. t, black before the episode
//! had four), rendered after every step, and the target's visible-pixel fraction from the
//! instance-id buffer.

use crate::actors::Actor;
use crate::episode::Weather;
use crate::geometry::{CameraModel, Pose4};
use crate::render::{render_camera_into, solo_coverage, static_mesh, Frame, RenderOptions, Scene};
use crate::town::Town;

/// Frames in the policy's history.
pub use crate::protocol::HISTORY_FRAMES as HISTORY;

#[derive(Clone, Debug)]
pub struct CameraFeed {
    frame_len: usize,
    /// `HISTORY` frames, oldest first, uint8 HWC each.
    frames: Vec<u8>,
    /// Visible target pixels over the pixels the target covers when drawn alone (0 if it
    /// covers none).
    pub pixel_fraction: f32,
    pub options: RenderOptions,
    scratch: Frame,
    solo: Frame,
}

impl CameraFeed {
    pub fn new(camera: &CameraModel, options: RenderOptions) -> Self {
        let s = camera.policy_size as usize;
        let frame_len = s * s * 3;
        Self {
            frame_len,
            frames: vec![0; HISTORY * frame_len],
            pixel_fraction: 0.0,
            options,
            scratch: Frame::default(),
            solo: Frame::default(),
        }
    }

    /// Renders the current view and makes it the newest frame.
    #[allow(clippy::too_many_arguments)]
    pub fn capture(
        &mut self,
        town: &Town,
        actors: &[Actor],
        target: usize,
        weather: &Weather,
        camera: &CameraModel,
        uav: &Pose4,
        frame_seed: u64,
    ) {
        let mesh = static_mesh(town);
        let scene = Scene {
            mesh: &mesh,
            bounds: town.bounds,
            actors,
            weather,
            overlay: None,
            frame_seed,
        };
        render_camera_into(&scene, camera, uav, &self.options, &mut self.scratch);
        self.frames.copy_within(self.frame_len.., 0);
        let newest = (HISTORY - 1) * self.frame_len;
        self.frames[newest..].copy_from_slice(&self.scratch.rgb);
        let alone = solo_coverage(
            &actors[target],
            target,
            camera,
            uav,
            &self.options,
            &mut self.solo,
        );
        let seen = self.scratch.pixels_of(target);
        self.pixel_fraction = if alone == 0 {
            0.0
        } else {
            (seen as f32 / alone as f32).min(1.0)
        };
    }

    /// The history, `HISTORY` frames of `policy_size` x `policy_size` x 3, oldest first.
    pub fn images(&self) -> &[u8] {
        &self.frames
    }
}
