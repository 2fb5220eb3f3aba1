//! The Foxglove messages cohort writes, as JSON with their JSON Schemas: the same bytes
//! for a finished run (`cohort export mcap`) and a live one (`cohort view`), so that one
//! layout (`docs/foxglove-layout.json`) serves both. [`scene`] is the 2-D scene in frame
//! `world`: every vehicle an arrow (grey once lost), the leader a larger red arrow, each
//! formation reference a sphere, the links in force grey lines from sender to receiver,
//! the links of the graph in force that are down (a fault, `cohort link`) red and
//! half transparent, and with `[safety]` on a disc of radius `D` around each live
//! vehicle. [`transforms`] is `/tf`, [`numbers`] every flat message of numbers
//! (`/leader`, `/vehicle/J/state`, `/vehicle/J/input`, `/vehicle/J/error`),
//! [`topology`] `/topology` and [`status`] `/status`.

use serde::Serialize;
use serde_json::{Value, json};

/// Nanoseconds of `t` seconds (0 before the origin).
pub fn nanos(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// The JSON Schema of a flat message of number fields.
pub fn numbers_schema(title: &str, fields: &[String]) -> Vec<u8> {
    let props: serde_json::Map<String, Value> = std::iter::once("t".to_string())
        .chain(fields.iter().cloned())
        .map(|f| (f, json!({"type": "number"})))
        .collect();
    json!({"title": title, "type": "object", "properties": props})
        .to_string()
        .into_bytes()
}

/// The JSON Schemas of Foxglove's `Vector3`, `Quaternion` and `Time`, shared by the
/// scene's and the transforms' schemas.
fn vector3_schema() -> Value {
    json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quaternion_schema() -> Value {
    json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
        "w": {"type": "number"}}})
}

fn time_schema() -> Value {
    json!({"type": "object", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer"}}})
}

/// The part of `foxglove.SceneUpdate`'s JSON Schema this file uses (Foxglove knows
/// the schema by its name; the fields follow foxglove's `SceneUpdate`).
pub fn scene_schema() -> Vec<u8> {
    let (vec3, quat, time) = (vector3_schema(), quaternion_schema(), time_schema());
    let color = json!({"type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"},
        "a": {"type": "number"}}});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let array = |items: Value| json!({"type": "array", "items": items});
    let arrow = json!({"type": "object", "properties": {"pose": pose, "shaft_length":
        {"type": "number"}, "shaft_diameter": {"type": "number"}, "head_length":
        {"type": "number"}, "head_diameter": {"type": "number"}, "color": color}});
    let sphere = json!({"type": "object", "properties": {"pose": pose, "size": vec3,
        "color": color}});
    let line = json!({"type": "object", "properties": {"type": {"type": "integer"},
        "pose": pose, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
        "points": array(vec3.clone()), "color": color, "colors": array(color.clone()),
        "indices": array(json!({"type": "integer"}))}});
    let text = json!({"type": "object", "properties": {"pose": pose, "billboard":
        {"type": "boolean"}, "font_size": {"type": "number"}, "scale_invariant":
        {"type": "boolean"}, "color": color, "text": {"type": "string"}}});
    let cylinder = json!({"type": "object", "properties": {"pose": pose, "size": vec3,
        "bottom_scale": {"type": "number"}, "top_scale": {"type": "number"}, "color": color}});
    let entity = json!({"type": "object", "properties": {
        "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
        "lifetime": time, "frame_locked": {"type": "boolean"},
        "metadata": array(json!({"type": "object"})),
        "arrows": array(arrow), "cubes": array(json!({"type": "object"})),
        "spheres": array(sphere), "cylinders": array(cylinder),
        "lines": array(line), "triangles": array(json!({"type": "object"})),
        "texts": array(text), "models": array(json!({"type": "object"}))}});
    json!({"title": "foxglove.SceneUpdate", "type": "object", "properties": {
        "deletions": array(json!({"type": "object"})), "entities": array(entity)}})
    .to_string()
    .into_bytes()
}

// The scene's and the transforms' messages are typed rather than `Value` trees: a
// 64-vehicle scene is some 1 500 JSON objects, 30 times a second in a live view, and
// building them as maps cost a viewer most of its time. Fields are declared in
// alphabetical order, the order a `Value` map writes them in, so the bytes are those of
// the map-built messages.

/// Foxglove's `Vector3`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}

/// Foxglove's `Quaternion`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Quaternion {
    w: f64,
    x: f64,
    y: f64,
    z: f64,
}

/// Foxglove's `Color`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Color {
    a: f64,
    b: f64,
    g: f64,
    r: f64,
}

/// Foxglove's `Time`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Time {
    nsec: u64,
    sec: u64,
}

impl Time {
    fn of(t: f64) -> Time {
        let ns = nanos(t);
        Time {
            nsec: ns % 1_000_000_000,
            sec: ns / 1_000_000_000,
        }
    }
}

/// Foxglove's `Pose`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Pose {
    orientation: Quaternion,
    position: Vector3,
}

/// An empty list of a kind of primitive cohort does not draw.
type None0 = [(); 0];

#[derive(Debug, Clone, Serialize)]
struct ArrowPrimitive {
    color: Color,
    head_diameter: f64,
    head_length: f64,
    pose: Pose,
    shaft_diameter: f64,
    shaft_length: f64,
}

#[derive(Debug, Clone, Serialize)]
struct SpherePrimitive {
    color: Color,
    pose: Pose,
    size: Vector3,
}

#[derive(Debug, Clone, Serialize)]
struct CylinderPrimitive {
    bottom_scale: f64,
    color: Color,
    pose: Pose,
    size: Vector3,
    top_scale: f64,
}

#[derive(Debug, Clone, Serialize)]
struct LinePrimitive {
    color: Color,
    colors: None0,
    indices: None0,
    points: Vec<Vector3>,
    pose: Pose,
    scale_invariant: bool,
    thickness: f64,
    /// 2: LINE_LIST, every two points a segment.
    #[serde(rename = "type")]
    kind: u8,
}

/// An entity of the scene with its primitives (the kinds not listed stay empty).
#[derive(Debug, Clone, Default, Serialize)]
struct Primitives {
    arrows: Vec<ArrowPrimitive>,
    spheres: Vec<SpherePrimitive>,
    cylinders: Vec<CylinderPrimitive>,
    lines: Vec<LinePrimitive>,
}

#[derive(Debug, Clone, Serialize)]
struct SceneEntity {
    arrows: Vec<ArrowPrimitive>,
    cubes: None0,
    cylinders: Vec<CylinderPrimitive>,
    frame_id: &'static str,
    frame_locked: bool,
    id: &'static str,
    lifetime: Time,
    lines: Vec<LinePrimitive>,
    metadata: None0,
    models: None0,
    spheres: Vec<SpherePrimitive>,
    texts: None0,
    timestamp: Time,
    triangles: None0,
}

/// A `foxglove.SceneUpdate` ([`scene`]), written by [`Message::to_json`].
#[derive(Debug, Clone, Serialize)]
pub struct SceneUpdate {
    deletions: None0,
    entities: Vec<SceneEntity>,
}

#[derive(Debug, Clone, Serialize)]
struct FrameTransform {
    child_frame_id: String,
    parent_frame_id: &'static str,
    rotation: Quaternion,
    timestamp: Time,
    translation: Vector3,
}

/// A `foxglove.FrameTransforms` ([`transforms`]), written by [`Message::to_json`].
#[derive(Debug, Clone, Serialize)]
pub struct FrameTransforms {
    transforms: Vec<FrameTransform>,
}

/// The JSON text of a typed message: structs of numbers, strings and lists, which
/// `serde_json` always serializes.
fn json_text(msg: &impl Serialize) -> String {
    serde_json::to_string(msg).expect("a message of numbers, strings and lists serializes")
}

/// A message cohort writes, as its JSON text: a `Value` for the small ones, typed for
/// the scene and the transforms (whose fields are in the order a `Value` map writes).
pub trait Message {
    fn to_json(&self) -> String;
}

impl<T: Serialize> Message for T {
    fn to_json(&self) -> String {
        json_text(self)
    }
}

/// An entity of the scene with its primitives.
fn entity(t: f64, id: &'static str, p: Primitives) -> SceneEntity {
    SceneEntity {
        arrows: p.arrows,
        cubes: [],
        cylinders: p.cylinders,
        frame_id: "world",
        frame_locked: false,
        id,
        lifetime: Time { nsec: 0, sec: 0 },
        lines: p.lines,
        metadata: [],
        models: [],
        spheres: p.spheres,
        texts: [],
        timestamp: Time::of(t),
        triangles: [],
    }
}

fn point(x: f64, y: f64) -> Vector3 {
    Vector3 { x, y, z: 0.0 }
}

fn pose(x: f64, y: f64, theta: f64) -> Pose {
    // A rotation by theta about z.
    let (s, c) = (theta / 2.0).sin_cos();
    Pose {
        orientation: Quaternion {
            w: c,
            x: 0.0,
            y: 0.0,
            z: s,
        },
        position: point(x, y),
    }
}

fn color(r: f64, g: f64, b: f64) -> Color {
    rgba(r, g, b, 1.0)
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { a, b, g, r }
}

fn arrow(x: f64, y: f64, theta: f64, size: f64, color: Color) -> ArrowPrimitive {
    ArrowPrimitive {
        color,
        head_diameter: 0.35 * size,
        head_length: 0.4 * size,
        pose: pose(x, y, theta),
        shaft_diameter: 0.15 * size,
        shaft_length: 0.6 * size,
    }
}

/// The JSON Schema of `cohort.Event`, a row of `events.csv` (`/events`).
pub const EVENT_SCHEMA: &[u8] = br#"{"title":"cohort.Event","type":"object","properties":{"t":{"type":"number"},"tick":{"type":"integer"},"kind":{"type":"string"},"detail":{"type":"string"}}}"#;

/// A `cohort.Event`.
pub fn event(t: f64, tick: u64, kind: &str, detail: &str) -> Value {
    json!({"t": t, "tick": tick, "kind": kind, "detail": detail})
}

/// A `cohort.Errors` (`/errors`): `worst`, the largest position and heading errors over
/// the live vehicles ([`cohort_runfolder::worst_errors`]).
pub fn errors(t: f64, worst: (f64, f64)) -> Value {
    json!({"t": t, "max_position_error": worst.0, "max_heading_error": worst.1})
}

/// One vehicle of a [`scene`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneVehicle {
    pub vehicle: usize,
    /// `(x, y, theta)`.
    pub pose: (f64, f64, f64),
    /// Its formation reference `(x, y)`.
    pub reference: (f64, f64),
    pub lost: bool,
}

/// What the scene shows of the links: `(sender, receiver)` pairs, 0 the leader.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneLinks {
    /// The links in force.
    pub up: Vec<(usize, usize)>,
    /// The links of the graph in force that are down (a fault, `cohort link`).
    pub down: Vec<(usize, usize)>,
}

/// `(sender, receiver)` pairs by receiver, then sender: one order whatever the source
/// (a frame's bit sets, a scenario's graph), so the live view and the export agree.
fn sorted(pairs: &[(usize, usize)]) -> Vec<(usize, usize)> {
    let mut v = pairs.to_vec();
    v.sort_by_key(|&(s, r)| (r, s));
    v
}

/// The `foxglove.SceneUpdate` at time `t`: the vehicles, the leader's pose `(x, y, theta)`
/// if it has one, the links, and `safety`, the `[safety]` distance `D` if the filter is
/// on (a disc of that radius around each live vehicle: no other vehicle's centre enters it).
pub fn scene(
    t: f64,
    vehicles: &[SceneVehicle],
    leader: Option<(f64, f64, f64)>,
    links: &SceneLinks,
    safety: Option<f64>,
) -> SceneUpdate {
    let mut positions = std::collections::BTreeMap::new();
    let mut arrows = Vec::with_capacity(vehicles.len());
    let mut refs = Vec::with_capacity(vehicles.len());
    let mut discs = Vec::new();
    for v in vehicles {
        let (x, y, th) = v.pose;
        positions.insert(v.vehicle, (x, y));
        let rgb = if v.lost {
            color(0.5, 0.5, 0.5)
        } else {
            color(0.12, 0.47, 0.71)
        };
        arrows.push(arrow(x, y, th, 1.0, rgb));
        let (rx, ry) = v.reference;
        refs.push(SpherePrimitive {
            color: rgba(1.0, 0.5, 0.05, 0.6),
            pose: pose(rx, ry, 0.0),
            size: Vector3 {
                x: 0.25,
                y: 0.25,
                z: 0.25,
            },
        });
        if let Some(d) = safety.filter(|_| !v.lost) {
            discs.push(CylinderPrimitive {
                bottom_scale: 1.0,
                color: rgba(0.17, 0.63, 0.17, 0.2),
                pose: pose(x, y, 0.0),
                size: Vector3 {
                    x: 2.0 * d,
                    y: 2.0 * d,
                    z: 0.01,
                },
                top_scale: 1.0,
            });
        }
    }
    let mut leader_arrows = Vec::new();
    if let Some((x, y, th)) = leader {
        positions.insert(0, (x, y));
        leader_arrows.push(arrow(x, y, th, 1.6, color(0.84, 0.15, 0.16)));
    }
    let segments = |pairs: &[(usize, usize)], thickness: f64, color: Color| {
        let mut points = Vec::with_capacity(2 * pairs.len());
        for (sender, receiver) in sorted(pairs) {
            if let (Some(a), Some(b)) = (positions.get(&sender), positions.get(&receiver)) {
                points.push(point(a.0, a.1));
                points.push(point(b.0, b.1));
            }
        }
        LinePrimitive {
            color,
            colors: [],
            indices: [],
            points,
            pose: pose(0.0, 0.0, 0.0),
            scale_invariant: false,
            thickness,
            kind: 2,
        }
    };
    let up = segments(&links.up, 0.04, color(0.3, 0.3, 0.3));
    let down = segments(&links.down, 0.03, rgba(0.84, 0.15, 0.16, 0.5));
    SceneUpdate {
        deletions: [],
        entities: vec![
            entity(
                t,
                "vehicles",
                Primitives {
                    arrows,
                    ..Default::default()
                },
            ),
            entity(
                t,
                "leader",
                Primitives {
                    arrows: leader_arrows,
                    ..Default::default()
                },
            ),
            entity(
                t,
                "references",
                Primitives {
                    spheres: refs,
                    ..Default::default()
                },
            ),
            entity(
                t,
                "links",
                Primitives {
                    lines: vec![up],
                    ..Default::default()
                },
            ),
            entity(
                t,
                "links_down",
                Primitives {
                    lines: vec![down],
                    ..Default::default()
                },
            ),
            entity(
                t,
                "safety",
                Primitives {
                    cylinders: discs,
                    ..Default::default()
                },
            ),
        ],
    }
}

/// The child frame of vehicle `j` in `/tf` (`leader` for 0).
pub fn frame_name(j: usize) -> String {
    if j == 0 {
        "leader".to_string()
    } else {
        format!("vehicle_{j}")
    }
}

/// The JSON Schema of `foxglove.FrameTransforms` (the fields this file uses).
pub fn transforms_schema() -> Vec<u8> {
    let (vec3, quat, time) = (vector3_schema(), quaternion_schema(), time_schema());
    json!({"title": "foxglove.FrameTransforms", "type": "object", "properties": {
        "transforms": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": time, "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"}, "translation": vec3, "rotation": quat}}}}})
    .to_string()
    .into_bytes()
}

/// `/tf` at time `t`: a `foxglove.FrameTransforms` with, for every vehicle and the
/// leader (if any), the transform from `world` to its frame ([`frame_name`]): its
/// position and its heading about z, so a panel can follow one vehicle.
pub fn transforms(
    t: f64,
    vehicles: &[SceneVehicle],
    leader: Option<(f64, f64, f64)>,
) -> FrameTransforms {
    let one = |j: usize, (x, y, th): (f64, f64, f64)| {
        let p = pose(x, y, th);
        FrameTransform {
            child_frame_id: frame_name(j),
            parent_frame_id: "world",
            rotation: p.orientation,
            timestamp: Time::of(t),
            translation: p.position,
        }
    };
    let transforms = leader
        .map(|l| one(0, l))
        .into_iter()
        .chain(vehicles.iter().map(|v| one(v.vehicle, v.pose)))
        .collect();
    FrameTransforms { transforms }
}

/// A flat message of numbers at time `t`: `t` and each `(name, value)`.
pub fn numbers<'a>(t: f64, fields: impl IntoIterator<Item = (&'a str, f64)>) -> Value {
    let mut m = serde_json::Map::new();
    m.insert("t".into(), json!(t));
    for (name, v) in fields {
        m.insert(name.to_string(), json!(v));
    }
    Value::Object(m)
}

/// The JSON Schema of `cohort.Topology`.
pub const TOPOLOGY_SCHEMA: &[u8] = br#"{"title":"cohort.Topology","type":"object","properties":{"t":{"type":"number"},"graph":{"type":"string"},"index":{"type":"integer"},"link_count":{"type":"integer"},"links":{"type":"array","items":{"type":"string"}},"down":{"type":"array","items":{"type":"string"}},"connected":{"type":"boolean"}}}"#;

/// A `cohort.Topology` (`/topology`): graph `name` (index `index` in the scenario) in
/// force, its links in force and those down as `receiver<-sender` (0 the leader), and
/// whether the links in force give every live vehicle a path from the leader.
pub fn topology(t: f64, name: &str, index: usize, links: &SceneLinks, connected: bool) -> Value {
    let text = |pairs: &[(usize, usize)]| -> Vec<String> {
        sorted(pairs)
            .into_iter()
            .map(|(s, r)| format!("{r}<-{s}"))
            .collect()
    };
    json!({"t": t, "graph": name, "index": index, "link_count": links.up.len(),
           "links": text(&links.up), "down": text(&links.down), "connected": connected})
}

/// Whether `up` (`(sender, receiver)`, 0 the leader) gives each of `live` a path from
/// the leader.
pub fn connected(up: &[(usize, usize)], live: &[usize]) -> bool {
    let mut reached = std::collections::BTreeSet::from([0usize]);
    loop {
        let before = reached.len();
        for &(s, r) in up {
            if reached.contains(&s) {
                reached.insert(r);
            }
        }
        if reached.len() == before {
            break;
        }
    }
    live.iter().all(|j| reached.contains(j))
}

/// The JSON Schema of `cohort.Status`.
pub fn status_schema() -> Vec<u8> {
    json!({"title": "cohort.Status", "type": "object", "properties": {
        "t": {"type": "number"}, "tick": {"type": "integer"},
        "last_tick": {"type": "integer"}, "graph": {"type": "integer"},
        "vehicles": {"type": "integer"}, "alive": {"type": "integer"},
        "connected": {"type": "boolean"}, "ended": {"type": "boolean"}}})
    .to_string()
    .into_bytes()
}

/// What `/status` says of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    pub tick: u64,
    pub last_tick: u64,
    /// Index of the graph in force.
    pub graph: usize,
    pub vehicles: usize,
    pub alive: usize,
    pub connected: bool,
    /// Whether it is the run's last tick.
    pub ended: bool,
}

/// A `cohort.Status` at time `t`.
pub fn status(t: f64, s: &Status) -> Value {
    json!({"t": t, "tick": s.tick, "last_tick": s.last_tick, "graph": s.graph,
           "vehicles": s.vehicles, "alive": s.alive, "connected": s.connected,
           "ended": s.ended})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heading_is_a_rotation_about_z() {
        let p = serde_json::to_value(pose(1.0, 2.0, std::f64::consts::PI)).unwrap();
        let q = &p["orientation"];
        assert!((q["z"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        assert!(q["w"].as_f64().unwrap().abs() < 1e-12);
        assert_eq!(q["x"], 0.0);
    }

    fn vehicle(j: usize, x: f64, lost: bool) -> SceneVehicle {
        SceneVehicle {
            vehicle: j,
            pose: (x, 0.5, 0.25),
            reference: (x, 1.0),
            lost,
        }
    }

    fn parsed(text: &str) -> Value {
        serde_json::from_str(text).unwrap()
    }

    /// The typed messages write their fields in the order a `Value` map does (sorted), so
    /// a message read back and written again is the same text.
    #[test]
    fn typed_messages_write_their_fields_in_sorted_order() {
        let vehicles = [vehicle(1, 1.0, false), vehicle(2, 2.0, true)];
        let links = SceneLinks {
            up: vec![(0, 1), (1, 2)],
            down: vec![(2, 1)],
        };
        let leader = Some((0.3, -0.2, 0.7));
        for text in [
            scene(1.25, &vehicles, leader, &links, Some(0.3)).to_json(),
            transforms(1.25, &vehicles, leader).to_json(),
        ] {
            assert_eq!(parsed(&text).to_string(), text);
        }
        // Control: a struct whose fields are not sorted is caught.
        #[derive(Serialize)]
        struct Unsorted {
            b: f64,
            a: f64,
        }
        let text = serde_json::to_string(&Unsorted { b: 1.0, a: 2.0 }).unwrap();
        assert_ne!(parsed(&text).to_string(), text);
    }

    fn entity_of(scene: &Value, id: &str) -> Value {
        let list = scene["entities"].as_array().unwrap();
        list.iter().find(|e| e["id"] == id).unwrap().clone()
    }

    #[test]
    fn down_links_and_safety_discs_are_drawn_apart_from_the_links_in_force() {
        let vehicles = [vehicle(1, 1.0, false), vehicle(2, 2.0, true)];
        let links = SceneLinks {
            up: vec![(0, 1)],
            down: vec![(1, 2)],
        };
        let s = parsed(&scene(1.0, &vehicles, Some((0.0, 0.0, 0.0)), &links, Some(0.3)).to_json());
        let entity = |id: &str| entity_of(&s, id);
        let up = &entity("links")["lines"][0];
        let down = &entity("links_down")["lines"][0];
        assert_eq!(up["points"].as_array().unwrap().len(), 2);
        assert_eq!(down["points"][1]["x"], 2.0);
        assert_eq!(down["color"]["a"], 0.5);
        // One disc, around the live vehicle only, of diameter 2 D.
        let discs = entity("safety")["cylinders"].as_array().unwrap().clone();
        assert_eq!(discs.len(), 1);
        assert_eq!(discs[0]["size"]["x"], 0.6);
        // Negative control: without [safety] no disc, without a down link no red line.
        let plain = parsed(&scene(1.0, &vehicles, None, &SceneLinks::default(), None).to_json());
        let ent = |id: &str| entity_of(&plain, id);
        assert!(ent("safety")["cylinders"].as_array().unwrap().is_empty());
        assert!(
            ent("links_down")["lines"][0]["points"]
                .as_array()
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn transforms_name_every_vehicle_and_the_leader() {
        let tf =
            parsed(&transforms(2.0, &[vehicle(3, 1.5, false)], Some((0.1, 0.2, 0.0))).to_json());
        let list = tf["transforms"].as_array().unwrap();
        assert_eq!(list.len(), 2);
        assert_eq!(list[0]["child_frame_id"], "leader");
        assert_eq!(list[1]["child_frame_id"], "vehicle_3");
        assert_eq!(list[1]["parent_frame_id"], "world");
        assert_eq!(list[1]["translation"]["x"], 1.5);
        assert_eq!(list[1]["timestamp"]["sec"], 2);
    }

    #[test]
    fn connected_needs_a_path_from_the_leader_to_every_live_vehicle() {
        assert!(connected(&[(0, 1), (1, 2)], &[1, 2]));
        assert!(!connected(&[(0, 1)], &[1, 2]));
        assert!(connected(&[(0, 1)], &[1]));
        let t = topology(
            0.0,
            "G",
            0,
            &SceneLinks {
                up: vec![(0, 1)],
                down: vec![(1, 2)],
            },
            false,
        );
        assert_eq!(t["links"][0], "1<-0");
        assert_eq!(t["down"][0], "2<-1");
        assert_eq!(t["link_count"], 1);
    }
}
