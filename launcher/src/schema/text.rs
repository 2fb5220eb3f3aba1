//! `cohort schema`'s text form: the contract as aligned tables, for a person reading it
//! in a terminal (the JSON form is the same document for programs).

use super::Contract;

/// The contract as aligned text tables.
pub fn text(c: &Contract) -> String {
    let mut out = String::new();
    let line = |out: &mut String, s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    let i = &c.iceoryx2;
    line(
        &mut out,
        format!(
            "cohort wire contract, schema version {} (iceoryx2 {})",
            c.schema_version, i.version
        ),
    );
    line(&mut out, String::new());
    for (k, v) in [
        ("config", i.config.to_string()),
        ("global.prefix", i.prefix.clone()),
        ("global.root_path", i.root_path.clone()),
        ("services under", i.services_root.clone()),
        (
            "attribute",
            format!("{} = \"{}\"", i.attribute_key, i.attribute_value),
        ),
        (
            "payload type names",
            format!("{}<Type>", i.payload_type_name_prefix),
        ),
        ("user header", i.user_header.to_string()),
        (
            "publishers",
            format!(
                "backpressure {}, max_loaned_samples {}",
                i.publisher_backpressure, i.publisher_max_loaned_samples
            ),
        ),
    ] {
        line(&mut out, format!("{k:<20} {v}"));
    }
    line(&mut out, String::new());
    line(&mut out, "Messages (offsets and sizes in bytes)".into());
    for t in &c.types {
        line(&mut out, String::new());
        line(
            &mut out,
            format!(
                "{} ({}): {} bytes, alignment {}",
                t.name, t.type_name, t.size, t.align
            ),
        );
        for f in &t.fields {
            line(
                &mut out,
                format!(
                    "  {:>4}  {:<16} {:<12} {:>4}",
                    f.offset, f.name, f.ty, f.size
                ),
            );
        }
    }
    line(&mut out, String::new());
    line(
        &mut out,
        "Publish-subscribe services (m followers; lockstep: no safe overflow, realtime: safe overflow)"
            .into(),
    );
    line(
        &mut out,
        format!(
            "  {:<22} {:<15} {:>6} {:>8} {:>8} {:>7} {:>6}",
            "service", "type", "pubs", "subs", "nodes", "buffer", "hosts"
        ),
    );
    for p in &c.publish_subscribe {
        line(
            &mut out,
            format!(
                "  {:<22} {:<15} {:>6} {:>8} {:>8} {:>7} {:>6}",
                p.name,
                p.payload,
                p.max_publishers,
                p.max_subscribers.text(),
                p.max_nodes.text(),
                p.subscriber_max_buffer_size,
                if p.crosses_hosts { "cross" } else { "local" }
            ),
        );
    }
    let e = &c.events.settings;
    line(&mut out, String::new());
    line(
        &mut out,
        format!(
            "Events ready, wake/<who>: max_notifiers {}, max_listeners {}, max_nodes {}, event_id_max_value {}",
            e.max_notifiers.text(),
            e.max_listeners,
            e.max_nodes.text(),
            e.event_id_max_value
        ),
    );
    line(&mut out, String::new());
    line(
        &mut out,
        "Broadcast.values and Command.extras by law".into(),
    );
    for l in &c.laws {
        line(
            &mut out,
            format!(
                "  {:<18} [{}]  extras [{}] (adaptive torque: [{}])",
                l.law,
                l.broadcast.join(", "),
                l.extras.join(", "),
                l.extras_adaptive.join(", ")
            ),
        );
    }
    if let Some(v) = &c.vehicle {
        line(&mut out, String::new());
        line(
            &mut out,
            format!(
                "Vehicle {} of {} ({} run{}): node name {}, process index {}",
                v.vehicle,
                v.scenario,
                v.mode,
                v.run_id
                    .as_deref()
                    .map_or(String::new(), |id| format!(" {id}")),
                v.node_name,
                v.process_index
            ),
        );
        line(
            &mut out,
            format!(
                "  plant {} state [{}] input [{}] (command kind {}), dt {} s, ticks 0..={}, control period {} s",
                v.plant_model,
                v.state.join(", "),
                v.input.join(", "),
                v.command_kind,
                v.dt,
                v.ticks,
                v.control_period
            ),
        );
        line(
            &mut out,
            format!(
                "  law {}, offset {:?}, broadcast [{}], extras [{}]",
                v.law,
                v.offset,
                v.broadcast.join(", "),
                v.extras.join(", ")
            ),
        );
        if v.turn_radius > 0.0 {
            line(
                &mut out,
                format!(
                    "  turning radius r_min {} m (the look-ahead law's floor)",
                    v.turn_radius
                ),
            );
        }
        if let Some(l) = &v.speed_limit {
            line(
                &mut out,
                format!(
                    "  speed limit v_max {} m/s, w_max {} rad/s",
                    l.v_max, l.w_max
                ),
            );
        }
        for g in &v.graphs {
            let n: Vec<String> = g
                .neighbours
                .iter()
                .map(|(i, w)| format!("{i} (a = {w})"))
                .collect();
            line(
                &mut out,
                format!(
                    "  graph {} {:<8} hears [{}], leader weight b = {}",
                    g.index,
                    g.name,
                    n.join(", "),
                    g.leader_weight
                ),
            );
        }
        line(&mut out, format!("  {}", v.safety.text()));
        for l in &v.loss {
            if l.delay_ticks > 0 || l.drop > 0.0 {
                line(
                    &mut out,
                    format!(
                        "  link {} <- {}: delay {} ticks, drop {}",
                        v.vehicle, l.sender, l.delay_ticks, l.drop
                    ),
                );
            }
        }
        line(
            &mut out,
            format!(
                "  fingerprint {} ({}; sent in the hello, checked by the launcher), covers: {}",
                v.fingerprint.value,
                v.fingerprint.algorithm,
                v.fingerprint.covers.join(", ")
            ),
        );
        line(&mut out, "  ports:".into());
        for p in &v.ports {
            line(
                &mut out,
                format!(
                    "    {:<10} {:<44} {:<13} {:>5}  {}",
                    p.port,
                    p.service,
                    p.payload,
                    p.buffer_size.map_or(String::new(), |b| b.to_string()),
                    p.purpose
                ),
            );
        }
        line(
            &mut out,
            format!(
                "  wakes after publishing: broadcast -> [{}], command -> [{}]",
                v.broadcast_wakes.join(", "),
                v.command_wakes.join(", ")
            ),
        );
    }
    out
}
