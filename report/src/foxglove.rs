//! The Foxglove messages cohort writes, as JSON with their JSON Schemas: the same bytes
//! for a finished run (`cohort export mcap`) and a live one (`cohort view`), so that one
//! layout (`docs/foxglove-layout.json`) serves both. [`scene`] is the 2-D scene in frame
//! `world`: every vehicle an arrow (grey once lost), the leader a larger red arrow, each
//! formation reference a sphere, the links in force lines from sender to receiver.

use serde_json::{Value, json};

/// Nanoseconds of `t` seconds (0 before the origin).
pub fn nanos(t: f64) -> u64 {
    (t * 1e9).round().max(0.0) as u64
}

/// `t` as a Foxglove `Time`.
pub fn stamp(t: f64) -> Value {
    let ns = nanos(t);
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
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

/// The part of `foxglove.SceneUpdate`'s JSON Schema this file uses (Foxglove knows
/// the schema by its name; the fields follow foxglove's `SceneUpdate`).
pub fn scene_schema() -> Vec<u8> {
    let vec3 = json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let quat = json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
        "w": {"type": "number"}}});
    let color = json!({"type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"},
        "a": {"type": "number"}}});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let time = json!({"type": "object", "properties": {
        "sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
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
    let entity = json!({"type": "object", "properties": {
        "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
        "lifetime": time, "frame_locked": {"type": "boolean"},
        "metadata": array(json!({"type": "object"})),
        "arrows": array(arrow), "cubes": array(json!({"type": "object"})),
        "spheres": array(sphere), "cylinders": array(json!({"type": "object"})),
        "lines": array(line), "triangles": array(json!({"type": "object"})),
        "texts": array(text), "models": array(json!({"type": "object"}))}});
    json!({"title": "foxglove.SceneUpdate", "type": "object", "properties": {
        "deletions": array(json!({"type": "object"})), "entities": array(entity)}})
    .to_string()
    .into_bytes()
}

/// An entity of the scene with its primitives (the others empty).
fn entity(t: f64, id: &str, arrows: Vec<Value>, spheres: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "timestamp": stamp(t), "frame_id": "world", "id": id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": false, "metadata": [],
        "arrows": arrows, "cubes": [], "spheres": spheres, "cylinders": [],
        "lines": lines, "triangles": [], "texts": [], "models": [],
    })
}

fn pose(x: f64, y: f64, theta: f64) -> Value {
    // A rotation by theta about z.
    let (s, c) = (theta / 2.0).sin_cos();
    json!({"position": {"x": x, "y": y, "z": 0.0},
           "orientation": {"x": 0.0, "y": 0.0, "z": s, "w": c}})
}

fn color(r: f64, g: f64, b: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": 1.0})
}

fn arrow(x: f64, y: f64, theta: f64, size: f64, rgb: Value) -> Value {
    json!({"pose": pose(x, y, theta), "shaft_length": 0.6 * size, "shaft_diameter":
        0.15 * size, "head_length": 0.4 * size, "head_diameter": 0.35 * size, "color": rgb})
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

/// The `foxglove.SceneUpdate` at time `t`: the vehicles, the leader's pose `(x, y, theta)`
/// if it has one, and the links in force as `(sender, receiver)` (0 is the leader).
pub fn scene(
    t: f64,
    vehicles: &[SceneVehicle],
    leader: Option<(f64, f64, f64)>,
    links: &[(usize, usize)],
) -> Value {
    let mut positions = std::collections::BTreeMap::new();
    let mut arrows = Vec::new();
    let mut refs = Vec::new();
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
        refs.push(
            json!({"pose": pose(rx, ry, 0.0), "size": {"x": 0.25, "y": 0.25, "z": 0.25},
                         "color": {"r": 1.0, "g": 0.5, "b": 0.05, "a": 0.6}}),
        );
    }
    let mut leader_arrows = Vec::new();
    if let Some((x, y, th)) = leader {
        positions.insert(0, (x, y));
        leader_arrows.push(arrow(x, y, th, 1.6, color(0.84, 0.15, 0.16)));
    }
    let mut points = Vec::new();
    for (sender, receiver) in links {
        if let (Some(a), Some(b)) = (positions.get(sender), positions.get(receiver)) {
            points.push(json!({"x": a.0, "y": a.1, "z": 0.0}));
            points.push(json!({"x": b.0, "y": b.1, "z": 0.0}));
        }
    }
    // LINE_LIST (2): every two points a segment.
    let line = json!({"type": 2, "pose": pose(0.0, 0.0, 0.0), "thickness": 0.04,
        "scale_invariant": false, "points": points, "color": color(0.3, 0.3, 0.3),
        "colors": [], "indices": []});
    json!({"deletions": [], "entities": [
        entity(t, "vehicles", arrows, vec![], vec![]),
        entity(t, "leader", leader_arrows, vec![], vec![]),
        entity(t, "references", vec![], refs, vec![]),
        entity(t, "links", vec![], vec![], vec![line]),
    ]})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heading_is_a_rotation_about_z() {
        let p = pose(1.0, 2.0, std::f64::consts::PI);
        let q = &p["orientation"];
        assert!((q["z"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        assert!(q["w"].as_f64().unwrap().abs() < 1e-12);
        assert_eq!(q["x"], 0.0);
    }
}
