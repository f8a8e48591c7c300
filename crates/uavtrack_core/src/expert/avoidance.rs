//! The expert's obstacle avoidance: the artificial potential field (APF) over static geometry
//! and actors, the altitude floor above traffic, and the swept step that slides along what it
//! would hit (parry's shape casts against the town's static scene).

use super::{APF_MAX_REPULSION, MARGIN_PEDESTRIAN, MARGIN_STATIC, MARGIN_VEHICLE};
use crate::actors::Actor;
use crate::geometry::{Pose4, Vec3};
use crate::town::Town;
use crate::uav::UavLimits;

/// Distance beyond the margin over which the repulsion fades in (metres).
pub(super) const APF_INFLUENCE: f32 = 1.5;
/// Look-ahead (s) at which moving actors are also checked.
pub(super) const ACTOR_LOOKAHEAD: f32 = 0.6;

/// The APF: repulsion from static geometry and from actors (now and a moment ahead), each
/// capped at [`APF_MAX_REPULSION`]; also says whether anything is within its margin's reach.
pub(super) fn apf(town: &Town, near: &[&Actor], p: Vec3, time: f32, radius: f32) -> (Vec3, bool) {
    let mut force = Vec3::ZERO;
    let mut close = false;
    let reach = MARGIN_STATIC + APF_INFLUENCE;
    if let Some((point, _)) = town.scene.nearest(p, radius + reach) {
        let away = p - point;
        let d = away.length();
        if d > 1e-4 {
            force += away / d * push(d - radius, MARGIN_STATIC);
            close |= d - radius < reach;
        }
    }
    for a in near {
        let margin = if a.is_vehicle() {
            MARGIN_VEHICLE
        } else {
            MARGIN_PEDESTRIAN
        };
        for lead in [0.0, ACTOR_LOOKAHEAD] {
            let c = a.pose.position() + a.velocity * (time + lead);
            let moved = Pose4::new(c.x, c.y, c.z, a.pose.yaw);
            let b = moved.world_to_body(p);
            let clamped = Vec3::new(
                b.x.clamp(-a.half.x, a.half.x),
                b.y.clamp(-a.half.y, a.half.y),
                b.z.clamp(-a.half.z, a.half.z),
            );
            let local = b - clamped;
            let d = local.length();
            if d - radius > margin + APF_INFLUENCE {
                continue;
            }
            close = true;
            let away = moved.body_to_world(local) - moved.position();
            // Flying over traffic is the natural way round it.
            let dir = if d > 1e-4 {
                (away / d + Vec3::new(0.0, 0.0, 1.0)).normalize()
            } else {
                Vec3::new(0.0, 0.0, 1.0)
            };
            force += dir * push(d - radius, margin);
        }
    }
    let m = force.length();
    if m > APF_MAX_REPULSION {
        force *= APF_MAX_REPULSION / m;
    }
    (force, close)
}

/// The lowest safe altitude over the actors whose inflated footprint covers `p` now or a moment
/// ahead: the UAV passes over traffic rather than through it.
pub(super) fn traffic_floor(near: &[&Actor], p: Vec3, time: f32, radius: f32) -> f32 {
    let mut floor = f32::NEG_INFINITY;
    for a in near {
        let margin = if a.is_vehicle() {
            MARGIN_VEHICLE
        } else {
            MARGIN_PEDESTRIAN
        };
        let reach = radius + margin;
        for lead in [0.0, ACTOR_LOOKAHEAD * 0.5, ACTOR_LOOKAHEAD] {
            let c = a.pose.position() + a.velocity * (time + lead);
            let b = Pose4::new(c.x, c.y, c.z, a.pose.yaw).world_to_body(p);
            if b.x.abs() <= a.half.x + reach && b.y.abs() <= a.half.y + reach {
                floor = floor.max(c.z + a.half.z + reach);
            }
        }
    }
    floor
}

/// Repulsion magnitude at `clearance` metres for an obstacle with `margin`.
pub(super) fn push(clearance: f32, margin: f32) -> f32 {
    let reach = margin + APF_INFLUENCE;
    if clearance >= reach {
        0.0
    } else {
        let x = ((reach - clearance) / reach).clamp(0.0, 1.0);
        (APF_MAX_REPULSION * x * x).min(APF_MAX_REPULSION)
    }
}

/// The step the world will execute unchanged: slid along surfaces, inside the per-tick limits
/// and never below the minimum altitude.
pub(super) fn safe_step(town: &Town, from: Vec3, motion: Vec3, limits: &UavLimits) -> Vec3 {
    let mut m = within_limits(slide(town, from, motion, limits.radius), limits);
    let wanted = motion.length();
    if wanted > 0.05 && m.length() < 0.3 * wanted {
        // Head-on into a surface sliding gives nothing: detour round it, the way that keeps
        // most of the intended progress.
        let (s, c) = (
            std::f32::consts::FRAC_PI_4.sin(),
            std::f32::consts::FRAC_PI_4.cos(),
        );
        let turn = |k: f32| {
            Vec3::new(
                motion.x * c - motion.y * s * k,
                motion.x * s * k + motion.y * c,
                motion.z,
            )
        };
        let side = |k: f32| Vec3::new(-motion.y * k, motion.x * k, motion.z);
        let up = Vec3::new(0.0, 0.0, limits.max_vertical);
        for alt in [turn(1.0), turn(-1.0), side(1.0), side(-1.0), up] {
            let cand = within_limits(slide(town, from, alt, limits.radius), limits);
            if cand.dot(motion) > m.dot(motion) + 1e-4
                || (m.length() < 1e-3 && cand.length() > 0.05)
            {
                m = cand;
                break;
            }
        }
    }
    if from.z + m.z < limits.min_altitude {
        m.z = (limits.min_altitude - from.z).min(limits.max_vertical);
        if let Some(hit) = town.scene.cast_ball_separating(from, limits.radius, m) {
            m *= (hit.toi - 0.02 / m.length().max(1e-3)).max(0.0);
        }
    }
    m
}

/// Scales a displacement uniformly into the per-tick limits (a prefix of a free straight
/// motion is free too).
pub(super) fn within_limits(m: Vec3, limits: &UavLimits) -> Vec3 {
    let h = (m.x * m.x + m.y * m.y).sqrt();
    let mut k: f32 = 1.0;
    if h > limits.max_horizontal {
        k = k.min(limits.max_horizontal / h);
    }
    if m.z.abs() > limits.max_vertical {
        k = k.min(limits.max_vertical / m.z.abs());
    }
    m * k
}

/// Collide and slide: moves as far as free space allows, then along the surface; the result is
/// a straight displacement that is itself free (the world executes straight moves).
pub(super) fn slide(town: &Town, from: Vec3, motion: Vec3, body_radius: f32) -> Vec3 {
    // Sweep with the margin, shrunk to the current clearance when already inside it, so that
    // motion along or away from a close surface is never blocked.
    let wanted = body_radius + MARGIN_STATIC;
    let radius = match town.scene.nearest(from, wanted) {
        Some((q, _)) => ((q - from).length() - 0.01).clamp(body_radius, wanted),
        None => wanted,
    };
    let end = slide_path(town, from, motion, radius);
    match town.scene.cast_ball_separating(from, radius, end) {
        None => end,
        Some(hit) => end * (hit.toi - 0.02 / end.length().max(1e-3)).max(0.0),
    }
}

pub(super) fn slide_path(town: &Town, from: Vec3, motion: Vec3, radius: f32) -> Vec3 {
    let mut pos = from;
    let mut rest = motion;
    for _ in 0..3 {
        if rest.length_squared() < 1e-10 {
            break;
        }
        match town.scene.cast_ball_separating(pos, radius, rest) {
            None => {
                pos += rest;
                break;
            }
            Some(hit) => {
                let len = rest.length();
                let toi = (hit.toi - 0.02 / len).max(0.0);
                pos += rest * toi;
                let remaining = rest * (1.0 - toi);
                let n = hit.normal;
                rest = remaining - n * remaining.dot(n).min(0.0);
            }
        }
    }
    pos - from
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actors::Actors;
    use crate::rng::Rng;

    /// A car of box `half` parked (yaw 0) with its centre level with `p` on the side `dir`
    /// (a unit axis) of it, `gap` metres clear of the UAV's ball.
    fn car_beside(actors: &mut Actors, p: Vec3, dir: Vec3, gap: f32, radius: f32) -> usize {
        let mut attrs = crate::actors::sample_vehicle_attributes(&mut Rng::new(1));
        attrs.kind = crate::actors::ActorKind::Car;
        attrs.size = [4.6, 1.8, 1.45];
        let half = Vec3::new(2.3, 0.9, 0.725);
        let c = p + dir * (half.dot(dir.abs()) + radius + gap);
        actors.park(attrs, Pose4::new(c.x, c.y, c.z, 0.0))
    }

    #[test]
    fn summed_repulsion_is_capped() {
        let town = Town::get("Town05", crate::town::RoadSource::Procedural).unwrap();
        let radius = UavLimits::default().radius;
        // 3 m over a road where no static geometry is within the APF's reach, so that only
        // the cars push.
        let p = (0..200)
            .map(|k| town.lane_point(0, 0, k as f32) + Vec3::new(0.0, 0.0, 3.0))
            .find(|p| {
                town.scene
                    .nearest(*p, radius + MARGIN_STATIC + APF_INFLUENCE)
                    .is_none()
            })
            .unwrap();
        assert_eq!(apf(&town, &[], p, 0.0, radius).0, Vec3::ZERO);
        // Each car alone (at rest: both look-ahead poses coincide) pushes with 0.72 of the cap;
        // three on three sides sum to about 1.6 times it.
        let mut actors = Actors::default();
        for dir in [Vec3::X, -Vec3::X, -Vec3::Y] {
            car_beside(&mut actors, p, dir, 0.8, radius);
        }
        let near: Vec<&Actor> = actors.list.iter().collect();
        let single = apf(&town, &near[..1], p, 0.0, radius).0.length();
        assert!(
            single > 0.6 * APF_MAX_REPULSION && single < APF_MAX_REPULSION,
            "{single}"
        );
        let (force, close) = apf(&town, &near, p, 0.0, radius);
        assert!(close);
        assert!(
            (force.length() - APF_MAX_REPULSION).abs() < 1e-4,
            "summed force {} not capped at {APF_MAX_REPULSION}",
            force.length()
        );
        // Away from the cars (the side ones cancel) and up, over them.
        assert!(
            force.x.abs() < 1e-4 && force.y > 0.0 && force.z > 0.0,
            "{force:?}"
        );
        // A farther car pushes less; none beyond the influence.
        let mut far = Actors::default();
        car_beside(&mut far, p, -Vec3::Y, 1.6, radius);
        car_beside(&mut far, p, Vec3::Y, 2.1, radius);
        let weak = apf(&town, &[&far.list[0]], p, 0.0, radius).0.length();
        assert!(weak > 0.0 && weak < 0.2 * APF_MAX_REPULSION, "{weak}");
        assert_eq!(apf(&town, &[&far.list[1]], p, 0.0, radius).0, Vec3::ZERO);
        assert!(push(0.2, MARGIN_PEDESTRIAN) > push(1.0, MARGIN_PEDESTRIAN));
    }
}
