//! CARLA's road networks, read from the SUMO networks that netconvert made of CARLA's
//! OpenDRIVE maps (`maps/TownXX.net.xml`, MIT-licensed, `maps/LICENSE-CARLA.txt`).
//!
//! A network gives every lane as a polyline with its width and speed limit, the lanes that
//! cross each junction (SUMO's "internal" lanes), the connections from lane to lane through
//! them, and each junction's outline. Sidewalks, crossings, buildings and street furniture
//! are not in the files. Coordinates are SUMO's: metres, x east and y north after the file's
//! `netOffset`, right-handed like OpenDRIVE (CARLA's Unreal frame mirrors y).

use crate::error::{CoreError, Result};
use roxmltree::{Document, Node};
use std::collections::HashMap;

/// What a lane is for, from its `type` attribute (internal lanes carry none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LaneKind {
    /// A lane that vehicles drive (CARLA's `driving`, and the internal lanes through junctions).
    Driving,
    /// A lane that vehicles may use in both directions (CARLA's `bidirectional`).
    Bidirectional,
    /// A parking strip along the road.
    Parking,
}

/// One lane: a polyline along its centre, in the direction of travel.
#[derive(Clone, Debug)]
pub struct NetLane {
    pub id: String,
    /// Index into [`RoadNetwork::edges`].
    pub edge: usize,
    /// 0 is the rightmost lane of its edge, as in SUMO.
    pub index: u8,
    pub kind: LaneKind,
    /// Whether it crosses a junction (SUMO's internal lanes, ids starting with `:`).
    pub internal: bool,
    pub shape: Vec<[f32; 2]>,
    pub width: f32,
    /// The speed limit (m/s).
    pub speed: f32,
    /// The length along the shape (m). The file's own `length` follows CARLA's reference line
    /// and departs from the shape on curves and tapers (by up to 97% on a tapering lane of
    /// Town06), so the shape, which is what vehicles drive, decides.
    pub length: f32,
}

/// One edge: the lanes of one direction of a road between two junctions, or one path across a
/// junction.
#[derive(Clone, Debug)]
pub struct NetEdge {
    pub id: String,
    /// Indices into [`RoadNetwork::junctions`]; internal edges have neither.
    pub from: Option<usize>,
    pub to: Option<usize>,
    /// Indices into [`RoadNetwork::lanes`], by lane index (rightmost first).
    pub lanes: Vec<usize>,
}

/// A connection from the end of one lane to the start of another, across a junction along its
/// internal lanes (`via`, in order: a left turn that waits inside the junction has two).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NetConnection {
    pub from: usize,
    pub to: usize,
    pub via: Vec<usize>,
}

/// A junction: its centre and its outline (a closed polygon, counter-clockwise or not).
#[derive(Clone, Debug)]
pub struct NetJunction {
    pub id: String,
    pub center: [f32; 2],
    pub shape: Vec<[f32; 2]>,
}

/// A whole network.
#[derive(Clone, Debug)]
pub struct RoadNetwork {
    pub lanes: Vec<NetLane>,
    pub edges: Vec<NetEdge>,
    /// Between non-internal lanes only (the `via` lane carries the path across).
    pub connections: Vec<NetConnection>,
    pub junctions: Vec<NetJunction>,
    /// (min_x, min_y, max_x, max_y) of the file's converted boundary.
    pub bounds: [f32; 4],
}

/// Lanes narrower than this (m) are left out: netconvert leaves a few slivers of CARLA's lane
/// sections behind (Town03 has a parking lane 0.00 m wide and 0.20 m long).
const MIN_LANE_WIDTH: f32 = 0.5;

fn bad(what: impl std::fmt::Display) -> CoreError {
    CoreError::Spec(format!("road network: {what}"))
}

fn attr<'a>(node: Node<'a, '_>, name: &str) -> Result<&'a str> {
    node.attribute(name).ok_or_else(|| {
        bad(format_args!(
            "<{}> at byte {} has no {name:?} attribute",
            node.tag_name().name(),
            node.range().start
        ))
    })
}

fn number(node: Node, name: &str) -> Result<f32> {
    let text = attr(node, name)?;
    text.parse::<f32>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| bad(format_args!("{name}={text:?} is not a finite number")))
}

/// A SUMO shape, `"x,y x,y ..."` or `"x,y,z ..."` (z is dropped: the towns are flat).
fn shape(text: &str) -> Result<Vec<[f32; 2]>> {
    text.split_whitespace()
        .map(|point| {
            let mut it = point.split(',').map(str::parse::<f32>);
            match (it.next(), it.next()) {
                (Some(Ok(x)), Some(Ok(y))) if x.is_finite() && y.is_finite() => Ok([x, y]),
                _ => Err(bad(format_args!("shape point {point:?} is not x,y"))),
            }
        })
        .collect()
}

/// The length of a polyline (m).
pub fn polyline_length(points: &[[f32; 2]]) -> f32 {
    points
        .windows(2)
        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
        .sum()
}

fn lane_kind(node: Node, internal: bool) -> Result<Option<LaneKind>> {
    Ok(match node.attribute("type") {
        None if internal => Some(LaneKind::Driving),
        Some("driving") => Some(LaneKind::Driving),
        Some("bidirectional") => Some(LaneKind::Bidirectional),
        Some("parking") => Some(LaneKind::Parking),
        // Lanes of other kinds (none in CARLA's eight towns) are left out of the network.
        Some(_) => None,
        None => {
            return Err(bad(format_args!(
                "lane {:?} has no type",
                node.attribute("id")
            )))
        }
    })
}

impl RoadNetwork {
    /// Reads a SUMO `.net.xml` network.
    ///
    /// Errors name the element and attribute that are missing or malformed.
    pub fn parse(xml: &str) -> Result<RoadNetwork> {
        let doc = Document::parse(xml).map_err(|e| bad(format_args!("not XML: {e}")))?;
        let net = doc.root_element();
        if net.tag_name().name() != "net" {
            return Err(bad(format_args!(
                "root is <{}>, expected <net>",
                net.tag_name().name()
            )));
        }
        let location = net
            .children()
            .find(|n| n.has_tag_name("location"))
            .ok_or_else(|| bad("no <location>"))?;
        let boundary: Vec<f32> = attr(location, "convBoundary")?
            .split(',')
            .filter_map(|v| v.parse().ok())
            .collect();
        let bounds = match boundary.as_slice() {
            &[x0, y0, x1, y1] if x0 < x1 && y0 < y1 => [x0, y0, x1, y1],
            _ => return Err(bad("convBoundary is not min_x,min_y,max_x,max_y")),
        };

        let mut junctions = Vec::new();
        let mut junction_index = HashMap::new();
        for j in net.children().filter(|n| n.has_tag_name("junction")) {
            if attr(j, "type")? == "internal" {
                continue; // SUMO's points inside a junction where internal lanes wait
            }
            let id = attr(j, "id")?;
            junction_index.insert(id, junctions.len());
            junctions.push(NetJunction {
                id: id.to_string(),
                center: [number(j, "x")?, number(j, "y")?],
                shape: j
                    .attribute("shape")
                    .map(shape)
                    .transpose()?
                    .unwrap_or_default(),
            });
        }

        let mut lanes = Vec::new();
        let mut edges = Vec::new();
        let mut lane_index = HashMap::new();
        for e in net.children().filter(|n| n.has_tag_name("edge")) {
            let internal = e.attribute("function") == Some("internal");
            let id = attr(e, "id")?;
            let end = |key: &str| -> Result<Option<usize>> {
                match e.attribute(key) {
                    None => Ok(None),
                    Some(j) => junction_index.get(j).copied().map(Some).ok_or_else(|| {
                        bad(format_args!("edge {id:?} names an unknown junction {j:?}"))
                    }),
                }
            };
            let (from, to) = (end("from")?, end("to")?);
            let mut edge_lanes = Vec::new();
            for l in e.children().filter(|n| n.has_tag_name("lane")) {
                let Some(kind) = lane_kind(l, internal)? else {
                    continue;
                };
                let lane_id = attr(l, "id")?;
                let points = shape(attr(l, "shape")?)?;
                if points.len() < 2 {
                    return Err(bad(format_args!(
                        "lane {lane_id:?} has fewer than 2 points"
                    )));
                }
                let index: u8 = attr(l, "index")?
                    .parse()
                    .map_err(|_| bad(format_args!("lane {lane_id:?}: index is not 0-255")))?;
                let width = number(l, "width")?;
                if width < MIN_LANE_WIDTH {
                    continue;
                }
                lane_index.insert(lane_id, lanes.len());
                edge_lanes.push(lanes.len());
                lanes.push(NetLane {
                    id: lane_id.to_string(),
                    edge: edges.len(),
                    index,
                    kind,
                    internal,
                    shape: points.clone(),
                    width,
                    speed: number(l, "speed")?,
                    length: polyline_length(&points),
                });
            }
            edge_lanes.sort_by_key(|&k| lanes[k].index);
            edges.push(NetEdge {
                id: id.to_string(),
                from,
                to,
                lanes: edge_lanes,
            });
        }

        let edge_index: HashMap<&str, usize> = edges
            .iter()
            .enumerate()
            .map(|(k, e)| (e.id.as_str(), k))
            .collect();
        // (from lane, to lane, its first internal lane), then each internal lane's next one
        let mut links = Vec::new();
        let mut next_internal: HashMap<usize, usize> = HashMap::new();
        for c in net.children().filter(|n| n.has_tag_name("connection")) {
            let lane_of = |edge_key: &str, lane_key: &str| -> Result<Option<usize>> {
                let edge = attr(c, edge_key)?;
                let k = *edge_index.get(edge).ok_or_else(|| {
                    bad(format_args!("connection names an unknown edge {edge:?}"))
                })?;
                let index: u8 = attr(c, lane_key)?
                    .parse()
                    .map_err(|_| bad(format_args!("connection {lane_key} is not 0-255")))?;
                Ok(edges[k]
                    .lanes
                    .iter()
                    .copied()
                    .find(|&l| lanes[l].index == index))
            };
            // Connections from or to lanes left out (of other kinds) are left out with them.
            let (Some(from), Some(to)) = (lane_of("from", "fromLane")?, lane_of("to", "toLane")?)
            else {
                continue;
            };
            let via =
                match c.attribute("via") {
                    None => None,
                    Some(v) => Some(*lane_index.get(v).ok_or_else(|| {
                        bad(format_args!("connection via an unknown lane {v:?}"))
                    })?),
                };
            if lanes[from].internal {
                if let Some(v) = via {
                    next_internal.insert(from, v);
                }
            } else {
                links.push((from, to, via));
            }
        }
        let connections = links
            .into_iter()
            .map(|(from, to, first)| {
                let mut via: Vec<usize> = first.into_iter().collect();
                while let Some(&next) = via.last().and_then(|l| next_internal.get(l)) {
                    if via.contains(&next) || via.len() > 8 {
                        return Err(bad(format_args!(
                            "a loop of internal lanes at {}",
                            lanes[next].id
                        )));
                    }
                    via.push(next);
                }
                Ok(NetConnection { from, to, via })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(RoadNetwork {
            lanes,
            edges,
            connections,
            junctions,
            bounds,
        })
    }

    /// The total length of the lanes between junctions (m), internal lanes left out.
    pub fn lane_length(&self) -> f32 {
        self.lanes
            .iter()
            .filter(|l| !l.internal)
            .map(|l| l.length)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn town(name: &str) -> RoadNetwork {
        let path = format!("{}/maps/{name}.net.xml", env!("CARGO_MANIFEST_DIR"));
        RoadNetwork::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    #[test]
    fn every_town_parses_with_the_lengths_carla_gives() {
        // Lane lengths between junctions, km (2.1 km in Town02 up to 25 km in Town04); the
        // files' own lengths sum to within 0.2% of these
        for (name, km) in [("Town02", 2.110), ("Town04", 25.003), ("Town10HD", 3.106)] {
            let net = town(name);
            assert!((net.lane_length() / 1000.0 - km).abs() < 0.001, "{name}");
        }
        for name in crate::town::ALL_TOWNS {
            let net = town(name);
            assert!(
                net.junctions.len() >= 16 && net.connections.len() >= 64,
                "{name}"
            );
            for lane in &net.lanes {
                assert!(
                    lane.width >= MIN_LANE_WIDTH && lane.speed > 0.0,
                    "{name} {}",
                    lane.id
                );
            }
        }
    }

    #[test]
    fn connections_join_the_ends_of_lanes() {
        let net = town("Town05");
        for c in &net.connections {
            let (from, to) = (&net.lanes[c.from], &net.lanes[c.to]);
            assert!(!from.internal && !to.internal);
            assert!(
                !c.via.is_empty(),
                "CARLA's junctions all have internal lanes"
            );
            let gap =
                |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let mut end = *from.shape.last().unwrap();
            for &v in &c.via {
                let lane = &net.lanes[v];
                assert!(
                    lane.internal && gap(end, lane.shape[0]) < 0.5,
                    "{} -> {}",
                    from.id,
                    lane.id
                );
                end = *lane.shape.last().unwrap();
            }
            assert!(gap(end, to.shape[0]) < 0.5, "{} -> {}", from.id, to.id);
        }
    }

    #[test]
    fn malformed_networks_are_named() {
        let err = |xml: &str| RoadNetwork::parse(xml).unwrap_err().to_string();
        assert!(err("<nope/>").contains("expected <net>"));
        assert!(err("<net><edge/></net>").contains("no <location>"));
        let head = r#"<net><location convBoundary="0,0,10,10"/>"#;
        assert!(err(r#"<net><location convBoundary="0,0,10"/></net>"#).contains("convBoundary"));
        let lane = |shape: &str| {
            format!(
                r#"{head}<edge id="e"><lane id="e_0" index="0" type="driving" speed="10" length="5" width="3" shape="{shape}"/></edge></net>"#
            )
        };
        assert!(RoadNetwork::parse(&lane("0,0 5,0")).is_ok());
        assert!(err(&lane("0,0 5,x")).contains(r#"shape point "5,x""#));
        assert!(err(&lane("0,0")).contains("fewer than 2 points"));
        assert!(
            err(&format!(r#"{head}<edge id="e" from="j"/></net>"#)).contains("unknown junction")
        );
    }
}
