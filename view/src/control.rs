//! `cohort view --allow-control`: the run steered from Foxglove (its Service Call panel)
//! through two Foxglove services, JSON encoded, each with JSON Schemas for its request and
//! response:
//!
//! | service | request | the CLI's equivalent |
//! |---|---|---|
//! | `/link` | `{"action": "disable" \| "enable", "receiver": R, "sender": S}` | `cohort link RUN_ID ACTION R S` |
//! | `/vehicle` | `{"action": "disable", "vehicle": J}` | `cohort vehicle RUN_ID disable J` |
//!
//! A call goes through the CLI's own code (`cohort_launcher::control::steer_link`,
//! `steer_vehicle`), so the topology manager logs it in `events.csv` as a `command` and
//! `cohort replay` repeats it. It answers `{"answer": "<what the CLI prints>", "tick":
//! <the tick it takes effect at>}`; a refusal (no such link, the run is over, busy, no
//! answer within `cohort link`'s default 5 s) is a service call failure with the CLI's
//! error text. Calls run on the server's blocking threads, never in the viewer's frame
//! loop.

use clap::ValueEnum;
use cohort_launcher::control::{
    DEFAULT_TIMEOUT, LinkAction, Steered, VehicleAction, steer_link, steer_vehicle,
};
use foxglove::Schema;
use foxglove::websocket::service::{Request, Service, ServiceSchema};
use serde_json::{Value, json};

/// The shape of a `/link` request, for failures naming it.
const LINK_SHAPE: &str = r#"{"action": "disable"|"enable", "receiver": R, "sender": S}"#;
/// The shape of a `/vehicle` request.
const VEHICLE_SHAPE: &str = r#"{"action": "disable", "vehicle": J}"#;

/// The services of a viewer of run `run_id` allowed to steer it.
pub fn services(run_id: &str) -> Vec<Service> {
    let id = run_id.to_string();
    let link = Service::builder(
        "/link",
        schema(
            "cohort.Link",
            json!({"action": {"type": "string", "enum": ["disable", "enable"]},
                   "receiver": {"type": "integer", "minimum": 1,
                                "description": "the vehicle that hears the link, 1..=m"},
                   "sender": {"type": "integer", "minimum": 0,
                              "description": "the vehicle it hears, 0..=m (0 = the leader)"}}),
        ),
    )
    .blocking_handler_fn(move |req: Request| {
        let v = parse(&req, LINK_SHAPE)?;
        let action = action::<LinkAction>(&v, LINK_SHAPE)?;
        let (receiver, sender) = (
            number(&v, "receiver", LINK_SHAPE)?,
            number(&v, "sender", LINK_SHAPE)?,
        );
        answer(steer_link(&id, action, receiver, sender, DEFAULT_TIMEOUT))
    });
    let id = run_id.to_string();
    let vehicle = Service::builder(
        "/vehicle",
        schema(
            "cohort.Vehicle",
            json!({"action": {"type": "string", "enum": ["disable"]},
                   "vehicle": {"type": "integer", "minimum": 1,
                               "description": "the follower, 1..=m"}}),
        ),
    )
    .blocking_handler_fn(move |req: Request| {
        let v = parse(&req, VEHICLE_SHAPE)?;
        let action = action::<VehicleAction>(&v, VEHICLE_SHAPE)?;
        let vehicle = number(&v, "vehicle", VEHICLE_SHAPE)?;
        answer(steer_vehicle(&id, action, vehicle, DEFAULT_TIMEOUT))
    });
    vec![link, vehicle]
}

/// A service schema `name` whose request has `properties` (all required) and whose
/// response is `{"answer", "tick"}`.
fn schema(name: &str, properties: Value) -> ServiceSchema {
    let required: Vec<&String> = properties
        .as_object()
        .map(|p| p.keys().collect())
        .unwrap_or_default();
    let request = json!({"title": format!("{name}Request"), "type": "object",
                         "properties": properties, "required": required});
    let response = json!({"title": format!("{name}Response"), "type": "object", "properties": {
        "answer": {"type": "string", "description": "what the CLI prints"},
        "tick": {"type": "integer", "description": "the tick the change takes effect at"}}});
    let jsonschema =
        |title: String, v: Value| Schema::new(title, "jsonschema", v.to_string().into_bytes());
    ServiceSchema::new(name)
        .with_request("json", jsonschema(format!("{name}Request"), request))
        .with_response("json", jsonschema(format!("{name}Response"), response))
}

/// The request's JSON object.
fn parse(req: &Request, shape: &str) -> Result<Value, String> {
    let v: Value = serde_json::from_slice(req.payload()).map_err(|e| {
        format!(
            "{}: not JSON ({e}); the request is {shape}",
            req.service_name()
        )
    })?;
    if !v.is_object() {
        return Err(format!("{}: the request is {shape}", req.service_name()));
    }
    Ok(v)
}

/// Field `action` of `v`, one of `A`'s values.
fn action<A: ValueEnum>(v: &Value, shape: &str) -> Result<A, String> {
    v["action"]
        .as_str()
        .and_then(|a| A::from_str(a, false).ok())
        .ok_or_else(|| format!("action {}: the request is {shape}", v["action"]))
}

/// Field `name` of `v`, a whole number.
fn number(v: &Value, name: &str, shape: &str) -> Result<u32, String> {
    v[name]
        .as_u64()
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| format!("{name} {}: the request is {shape}", v[name]))
}

/// The response to an accepted change; the CLI's error text for a refused one.
fn answer(r: Result<Steered, cohort_launcher::control::ControlError>) -> Result<Vec<u8>, String> {
    let s = r.map_err(|e| e.to_string())?;
    Ok(
        json!({"answer": s.answer, "tick": s.response.effective_tick})
            .to_string()
            .into_bytes(),
    )
}
