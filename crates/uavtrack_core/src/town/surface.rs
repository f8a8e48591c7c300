//! Flat ground surfaces of a CARLA town as triangles: a strip along each lane (its polyline
//! widened by its width) and each junction's outline, triangulated by ear clipping.

/// Twice the signed area of a polygon (counter-clockwise positive).
fn twice_area(poly: &[[f32; 2]]) -> f32 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

/// The area of a simple polygon (either orientation).
pub fn polygon_area(poly: &[[f32; 2]]) -> f32 {
    0.5 * twice_area(poly).abs()
}

fn cross(o: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

fn inside(p: [f32; 2], a: [f32; 2], b: [f32; 2], c: [f32; 2]) -> bool {
    cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
}

/// Triangles (indices into `poly`) covering a simple polygon, by ear clipping.
///
/// A repeated closing point and repeated neighbours are tolerated. A polygon that is not
/// simple (netconvert's outlines fold over themselves at a few sharp corners) gets as many
/// ears as can be cut, then a fan over the rest, so its surface is never left with a hole.
pub fn triangulate(poly: &[[f32; 2]]) -> Vec<[usize; 3]> {
    let mut ring: Vec<usize> = Vec::with_capacity(poly.len());
    for (i, p) in poly.iter().enumerate() {
        let same =
            |q: &usize| (poly[*q][0] - p[0]).abs() < 1e-4 && (poly[*q][1] - p[1]).abs() < 1e-4;
        if !ring.last().is_some_and(same) {
            ring.push(i);
        }
    }
    while ring.len() > 1 && {
        let (a, b) = (poly[ring[0]], poly[*ring.last().unwrap()]);
        (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4
    } {
        ring.pop();
    }
    let ccw = twice_area(&ring.iter().map(|&i| poly[i]).collect::<Vec<_>>()) >= 0.0;
    if !ccw {
        ring.reverse();
    }
    let mut out = Vec::with_capacity(ring.len().saturating_sub(2));
    let mut misses = 0;
    let mut k = 0;
    while ring.len() > 3 && misses < ring.len() {
        let n = ring.len();
        let (ia, ib, ic) = (ring[(k + n - 1) % n], ring[k % n], ring[(k + 1) % n]);
        let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
        let convex = cross(a, b, c) > 1e-6;
        let ear = convex
            && ring
                .iter()
                .filter(|&&j| j != ia && j != ib && j != ic)
                .all(|&j| !inside(poly[j], a, b, c));
        if ear {
            out.push([ia, ib, ic]);
            ring.remove(k % n);
            misses = 0;
        } else {
            k += 1;
            misses += 1;
        }
    }
    // what is left: one triangle, or a knot that no ear cuts (a fan keeps it covered)
    for w in 1..ring.len().saturating_sub(1) {
        out.push([ring[0], ring[w], ring[w + 1]]);
    }
    out
}

/// A polyline moved sideways by `d` (m, positive to the left of its direction).
///
/// Joints are mitred, with the miter capped at 2x `d` so that a hairpin stays bounded.
/// Repeated points should be dropped first ([`super::drive::Polyline::new`]).
pub fn offset_line(line: &[[f32; 2]], d: f32) -> Vec<[f32; 2]> {
    let n = line.len();
    let dir = |i: usize| {
        let (a, b) = (line[i], line[i + 1]);
        let l = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2))
            .sqrt()
            .max(1e-6);
        [(b[0] - a[0]) / l, (b[1] - a[1]) / l]
    };
    line.iter()
        .enumerate()
        .map(|(i, &point)| {
            if n < 2 {
                return point;
            }
            let (bisector, stretch) = match i {
                0 => (dir(0), 1.0),
                _ if i == n - 1 => (dir(n - 2), 1.0),
                _ => {
                    let (p, q) = (dir(i - 1), dir(i));
                    let m = [p[0] + q[0], p[1] + q[1]];
                    let l = (m[0] * m[0] + m[1] * m[1]).sqrt().max(1e-6);
                    let b = [m[0] / l, m[1] / l];
                    // 1 / cos(half the turn), capped
                    (b, (1.0 / (b[0] * q[0] + b[1] * q[1]).max(0.5)).min(2.0))
                }
            };
            let k = d * stretch;
            [point[0] - bisector[1] * k, point[1] + bisector[0] * k]
        })
        .collect()
}

/// A strip of `width` along a polyline: its outline, left side forward then right side back.
pub fn strip_outline(line: &[[f32; 2]], width: f32) -> Vec<[f32; 2]> {
    let mut outline = offset_line(line, 0.5 * width);
    outline.extend(offset_line(line, -0.5 * width).into_iter().rev());
    outline
}

#[cfg(test)]
mod tests {
    use super::*;

    fn covered(poly: &[[f32; 2]]) -> f32 {
        triangulate(poly)
            .iter()
            .map(|t| polygon_area(&[poly[t[0]], poly[t[1]], poly[t[2]]]))
            .sum()
    }

    #[test]
    fn ear_clipping_covers_convex_and_concave_polygons_in_either_orientation() {
        let square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0], [0.0, 0.0]];
        assert_eq!(triangulate(&square).len(), 2);
        assert!((covered(&square) - 4.0).abs() < 1e-5);
        let mut ell = vec![
            [0.0, 0.0],
            [3.0, 0.0],
            [3.0, 1.0],
            [1.0, 1.0],
            [1.0, 3.0],
            [0.0, 3.0],
        ];
        assert!((polygon_area(&ell) - 5.0).abs() < 1e-5);
        assert!((covered(&ell) - 5.0).abs() < 1e-5);
        ell.reverse();
        assert!((covered(&ell) - 5.0).abs() < 1e-5);
    }

    #[test]
    fn a_strip_has_the_area_of_its_length_times_its_width() {
        let straight = strip_outline(&[[0.0, 0.0], [10.0, 0.0]], 3.0);
        assert!((polygon_area(&straight) - 30.0).abs() < 1e-4);
        // a right angle: the mitred strip covers (10 + 10) x 3 exactly
        let bend = strip_outline(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], 3.0);
        assert!((polygon_area(&bend) - 60.0).abs() < 1e-3);
        assert!((covered(&bend) - 60.0).abs() < 1e-3);
    }

    #[test]
    fn every_junction_outline_is_covered() {
        for name in crate::town::ALL_TOWNS {
            let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
            let xml = std::fs::read_to_string(path).unwrap();
            let net = crate::town::network::RoadNetwork::parse(&xml).unwrap();
            for j in net.junctions.iter().filter(|j| j.shape.len() >= 3) {
                let (want, got) = (polygon_area(&j.shape), covered(&j.shape));
                // a folded outline's fan may cover a little more than its signed area
                assert!(
                    got >= 0.99 * want && got <= 1.2 * want + 1.0,
                    "{name} {}: {got} of {want}",
                    j.id
                );
            }
        }
    }
}
