//! The actors' figures: cars (body, cabin, wheels, lights, night beams), bicycles and
//! motorcycles with riders, and pedestrians whose height, proportions, hair and clothes show
//! their age bracket and gender.

use super::mesh::{rgb, Mesh, ALWAYS_LIT, LIT_AT_NIGHT, NIGHT_ONLY, NO_CULL};
use crate::actors::{Actor, ActorKind, AgeBracket, Gender};
use crate::geometry::{Pose4, Vec3};

const SKIN: [[f32; 3]; 3] = [[0.87, 0.69, 0.56], [0.67, 0.49, 0.36], [0.45, 0.32, 0.24]];
const TYRE: [f32; 3] = [0.06, 0.06, 0.07];
const GLASS: [f32; 3] = [0.12, 0.15, 0.2];

/// The figure of one actor, its triangles tagged with `id`.
///
/// Without `detail` (a figure a few pixels tall) only the parts that carry its colour and
/// shape are drawn: a car's body and cabin, a walker's legs, torso and head.
pub fn actor_mesh(a: &Actor, id: u32, m: &mut Mesh, detail: bool) {
    // The figure stands on the ground: build it in a frame at the box's foot.
    let foot = Pose4::new(a.pose.x, a.pose.y, a.pose.z - a.half.z, a.pose.yaw);
    let body = rgb(a.attrs.color);
    let second = rgb(a.attrs.secondary);
    let (l, w, h) = (a.half.x, a.half.y, a.half.z * 2.0);
    let skin = SKIN[(id as usize) % 3];
    match a.attrs.kind {
        ActorKind::Car => {
            let wheel = 0.33f32.min(h * 0.22);
            let body_h = h * 0.5;
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, wheel + body_h * 0.5 - 0.05),
                Vec3::new(l, w, body_h * 0.5),
                body,
                id,
                0,
                false,
            );
            let cab_h = h - wheel - body_h + 0.05;
            let cab = Vec3::new(-l * 0.08, 0.0, h - cab_h * 0.5);
            m.cuboid(
                &foot,
                cab,
                Vec3::new(l * 0.52, w * 0.9, cab_h * 0.5),
                GLASS,
                id,
                0,
                false,
            );
            m.cuboid(
                &foot,
                cab + Vec3::new(0.0, 0.0, cab_h * 0.5 - 0.04),
                Vec3::new(l * 0.5, w * 0.88, 0.05),
                body,
                id,
                0,
                false,
            );
            if !detail {
                return;
            }
            for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                m.cuboid(
                    &foot,
                    Vec3::new(sx * l * 0.65, sy * (w - 0.12), wheel),
                    Vec3::new(wheel, 0.13, wheel),
                    TYRE,
                    id,
                    0,
                    false,
                );
            }
            m.cuboid(
                &foot,
                Vec3::new(l + 0.01, w * 0.7, wheel + body_h * 0.7),
                Vec3::new(0.02, 0.15, 0.07),
                [1.0, 1.0, 0.9],
                id,
                LIT_AT_NIGHT,
                false,
            );
            m.cuboid(
                &foot,
                Vec3::new(l + 0.01, -w * 0.7, wheel + body_h * 0.7),
                Vec3::new(0.02, 0.15, 0.07),
                [1.0, 1.0, 0.9],
                id,
                LIT_AT_NIGHT,
                false,
            );
            // Headlight beams on the road ahead at night.
            let beam = [
                foot.body_to_world(Vec3::new(l, w * 0.8, 0.07)),
                foot.body_to_world(Vec3::new(l + 12.0, w * 2.2, 0.07)),
                foot.body_to_world(Vec3::new(l + 12.0, -w * 2.2, 0.07)),
                foot.body_to_world(Vec3::new(l, -w * 0.8, 0.07)),
            ];
            m.quad(
                [beam[3], beam[2], beam[1], beam[0]],
                [0.62, 0.6, 0.5],
                id,
                NIGHT_ONLY | LIT_AT_NIGHT | NO_CULL,
            );
            m.cuboid(
                &foot,
                Vec3::new(-l - 0.01, w * 0.7, wheel + body_h * 0.7),
                Vec3::new(0.02, 0.14, 0.06),
                [0.9, 0.05, 0.05],
                id,
                ALWAYS_LIT,
                false,
            );
            m.cuboid(
                &foot,
                Vec3::new(-l - 0.01, -w * 0.7, wheel + body_h * 0.7),
                Vec3::new(0.02, 0.14, 0.06),
                [0.9, 0.05, 0.05],
                id,
                ALWAYS_LIT,
                false,
            );
        }
        ActorKind::Bicycle | ActorKind::Motorcycle => {
            let moto = a.attrs.kind == ActorKind::Motorcycle;
            let r = if moto { 0.32 } else { 0.34 };
            for sx in [1.0, -1.0] {
                m.cuboid(
                    &foot,
                    Vec3::new(sx * (l - r), 0.0, r),
                    Vec3::new(r, 0.04, r),
                    TYRE,
                    id,
                    0,
                    false,
                );
            }
            let frame_h = if moto { 0.28 } else { 0.06 };
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, r + 0.15),
                Vec3::new(l * 0.55, if moto { 0.2 } else { 0.04 }, frame_h),
                body,
                id,
                0,
                false,
            );
            // The rider: legs, torso leaning forward, arms to the bars, head.
            m.cuboid(
                &foot,
                Vec3::new(-0.1, 0.0, r + 0.35),
                Vec3::new(0.12, 0.16, 0.3),
                rgb([40, 40, 60]),
                id,
                0,
                false,
            );
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, r + 0.85),
                Vec3::new(0.14, 0.2, 0.28),
                second,
                id,
                0,
                false,
            );
            m.cuboid(
                &foot,
                Vec3::new(0.3, 0.0, r + 0.9),
                Vec3::new(0.22, 0.24, 0.05),
                second,
                id,
                0,
                false,
            );
            let head = if moto { body } else { skin };
            m.blob(
                foot.body_to_world(Vec3::new(0.05, 0.0, r + 1.27)),
                Vec3::splat(0.13),
                head,
                id,
            );
        }
        ActorKind::Pedestrian if !detail => {
            let legs = a.half.z * 0.9;
            let half_w = a.half.y * 0.8;
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, legs * 0.5),
                Vec3::new(0.08, half_w * 0.6, legs * 0.5),
                second,
                id,
                0,
                false,
            );
            let torso = a.half.z * 0.75;
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, legs + torso * 0.5),
                Vec3::new(0.1, half_w, torso * 0.5),
                body,
                id,
                0,
                false,
            );
            let head = a.half.z * 2.0 - legs - torso;
            m.cuboid(
                &foot,
                Vec3::new(0.0, 0.0, legs + torso + head * 0.5),
                Vec3::splat(head * 0.45),
                skin,
                id,
                0,
                false,
            );
        }
        ActorKind::Pedestrian => pedestrian(m, &foot, a, id, body, second, skin),
    }
}

fn pedestrian(
    m: &mut Mesh,
    foot: &Pose4,
    a: &Actor,
    id: u32,
    shirt: [f32; 3],
    legs: [f32; 3],
    skin: [f32; 3],
) {
    let h = a.half.z * 2.0;
    let child = a.attrs.age == Some(AgeBracket::Child);
    let female = a.attrs.gender == Some(Gender::Female);
    // Children have relatively larger heads and shorter legs.
    let head_r = if child { h * 0.09 } else { h * 0.065 };
    let leg_h = h * if child { 0.42 } else { 0.47 };
    let torso_h = h - leg_h - head_r * 2.0;
    let sw = a.half.y * 0.85; // shoulder half-width
                              // Walking: legs swing with the distance walked (deterministic in the pose).
    let phase = (a.pose.x * 2.1 + a.pose.y * 2.1).sin()
        * if a.velocity.length() > 0.2 { 0.12 } else { 0.0 };
    for (side, ph) in [(1.0, phase), (-1.0, -phase)] {
        m.cuboid(
            foot,
            Vec3::new(ph, side * sw * 0.45, leg_h * 0.5),
            Vec3::new(0.07, sw * 0.28, leg_h * 0.5),
            legs,
            id,
            0,
            false,
        );
    }
    if female {
        // A skirt or dress widens the hips.
        m.cuboid(
            foot,
            Vec3::new(0.0, 0.0, leg_h * 0.85),
            Vec3::new(0.13, sw * 0.95, leg_h * 0.2),
            legs,
            id,
            0,
            false,
        );
    }
    let torso_w = if female { sw * 0.85 } else { sw };
    m.cuboid(
        foot,
        Vec3::new(0.0, 0.0, leg_h + torso_h * 0.5),
        Vec3::new(0.1, torso_w, torso_h * 0.5),
        shirt,
        id,
        0,
        false,
    );
    for (side, ph) in [(1.0, -phase), (-1.0, phase)] {
        m.cuboid(
            foot,
            Vec3::new(ph, side * (torso_w + 0.05), leg_h + torso_h * 0.5),
            Vec3::new(0.05, 0.05, torso_h * 0.48),
            shirt,
            id,
            0,
            false,
        );
    }
    let head = Vec3::new(0.0, 0.0, leg_h + torso_h + head_r);
    m.cuboid(foot, head, Vec3::splat(head_r * 0.9), skin, id, 0, false);
    let hair = if female {
        [0.25, 0.15, 0.08]
    } else {
        [0.12, 0.1, 0.08]
    };
    let hair_len = if female { head_r * 1.6 } else { head_r * 0.5 };
    m.cuboid(
        foot,
        head + Vec3::new(-head_r * 0.35, 0.0, head_r * 0.9 - hair_len * 0.5),
        Vec3::new(head_r * 0.7, head_r * 0.95, hair_len * 0.5 + 0.01),
        hair,
        id,
        0,
        false,
    );
}
