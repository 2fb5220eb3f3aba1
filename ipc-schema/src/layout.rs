//! The byte layout of every message type, read off the Rust definitions themselves
//! (`size_of`, `align_of`, `offset_of!` and each field's declared type), so that what
//! `cohort schema` prints, what `README.md` documents and what a foreign process maps can
//! be checked against one source and never drift.

use crate::{
    Applied, Broadcast, Command, ControlRequest, ControlResponse, EventRecord, Frame, Header,
    Hello, LeaderSample, ProcessExit, RunControl, SensorSample, Topology, TunnelBeacon,
};

/// The scalar types messages are built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U8,
    U32,
    I32,
    U64,
    F64,
}

impl Scalar {
    /// The name used in the documentation and by iceoryx2's type names (`u32`, `f64`).
    pub fn name(self) -> &'static str {
        match self {
            Scalar::U8 => "u8",
            Scalar::U32 => "u32",
            Scalar::I32 => "i32",
            Scalar::U64 => "u64",
            Scalar::F64 => "f64",
        }
    }

    /// Bytes.
    pub fn size(self) -> usize {
        match self {
            Scalar::U8 => 1,
            Scalar::U32 | Scalar::I32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }
}

/// A field's type: a scalar, a (nested) fixed array of one, or the common [`Header`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FieldType {
    Scalar(Scalar),
    /// `dims` outermost first, as C declares it: `f64 inputs[64][2]` is `[64, 2]`.
    Array {
        of: Scalar,
        dims: Vec<usize>,
    },
    /// The message header (32 bytes).
    Header,
}

impl FieldType {
    /// `u32`, `f64[5]`, `f64[64][2]`, `Header`.
    pub fn text(&self) -> String {
        match self {
            FieldType::Scalar(s) => s.name().to_string(),
            FieldType::Array { of, dims } => {
                let mut t = of.name().to_string();
                for d in dims {
                    t.push_str(&format!("[{d}]"));
                }
                t
            }
            FieldType::Header => "Header".to_string(),
        }
    }

    /// Bytes.
    pub fn size(&self) -> usize {
        match self {
            FieldType::Scalar(s) => s.size(),
            FieldType::Array { of, dims } => of.size() * dims.iter().product::<usize>(),
            FieldType::Header => size_of::<Header>(),
        }
    }
}

/// A Rust type that may appear as a message field.
pub trait Wire {
    fn field_type() -> FieldType;
}

macro_rules! scalar {
    ($t:ty, $s:expr) => {
        impl Wire for $t {
            fn field_type() -> FieldType {
                FieldType::Scalar($s)
            }
        }
    };
}
scalar!(u8, Scalar::U8);
scalar!(u32, Scalar::U32);
scalar!(i32, Scalar::I32);
scalar!(u64, Scalar::U64);
scalar!(f64, Scalar::F64);

impl Wire for Header {
    fn field_type() -> FieldType {
        FieldType::Header
    }
}

impl<T: Wire, const N: usize> Wire for [T; N] {
    fn field_type() -> FieldType {
        match T::field_type() {
            FieldType::Scalar(of) => FieldType::Array { of, dims: vec![N] },
            FieldType::Array { of, dims } => {
                let mut all = vec![N];
                all.extend(dims);
                FieldType::Array { of, dims: all }
            }
            // No message holds an array of headers.
            FieldType::Header => FieldType::Header,
        }
    }
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldLayout {
    pub name: &'static str,
    pub offset: usize,
    pub ty: FieldType,
}

/// One message type: its iceoryx2 type name, size, alignment and fields in offset order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeLayout {
    /// The Rust (and documentation) name, e.g. `SensorSample`.
    pub name: &'static str,
    /// The payload type name every opener must give iceoryx2, e.g. `cohort::SensorSample`.
    pub type_name: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<FieldLayout>,
}

/// The type of the field a projection points at (the projection is never called: it only
/// lets the compiler name the field's declared type).
fn type_of<S, F: Wire>(_project: fn(&S) -> &F) -> FieldType {
    F::field_type()
}

macro_rules! layout {
    ($t:ident { $($field:ident),* $(,)? }) => {
        TypeLayout {
            name: stringify!($t),
            type_name: concat!("cohort::", stringify!($t)),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(FieldLayout {
                name: stringify!($field),
                offset: core::mem::offset_of!($t, $field),
                ty: type_of::<$t, _>(|s| &s.$field),
            }),*],
        }
    };
}

/// Every type on the wire, the header first.
pub fn layouts() -> Vec<TypeLayout> {
    vec![
        layout!(Header {
            schema_version,
            source,
            tick,
            sim_time,
            send_time_ns
        }),
        layout!(SensorSample {
            header,
            vehicle,
            alive,
            state,
            sensed,
            reserved,
            sensed_vehicles,
            sensed_rel
        }),
        layout!(Command {
            header,
            vehicle,
            kind,
            input,
            extras,
            dropped,
            filter,
            reserved
        }),
        layout!(LeaderSample {
            header,
            pose,
            vel,
            acc
        }),
        layout!(Broadcast {
            header,
            vehicle,
            reserved,
            values
        }),
        layout!(Topology {
            header,
            graph,
            events,
            epoch,
            links,
            leader_links,
            alive
        }),
        layout!(Applied {
            header,
            vehicles,
            reserved,
            saturations,
            inputs
        }),
        layout!(RunControl {
            header,
            command,
            reserved,
            arg
        }),
        layout!(ControlRequest {
            header,
            op,
            receiver,
            sender,
            vehicle,
            client,
            sequence
        }),
        layout!(ControlResponse {
            header,
            status,
            vehicles,
            effective_tick,
            ticks,
            plant_tick,
            graph,
            flags,
            epoch,
            alive,
            leader_links,
            links,
            graph_name_len,
            reserved,
            graph_name,
            client,
            sequence
        }),
        layout!(EventRecord {
            header,
            kind_len,
            detail_len,
            kind,
            detail
        }),
        layout!(ProcessExit {
            header,
            index,
            pid,
            code,
            signal,
            host
        }),
        layout!(Hello {
            header,
            vehicle,
            mode,
            fingerprint,
            ticks,
            scenario_len,
            run_id_len,
            scenario,
            run_id
        }),
        layout!(Frame {
            header,
            vehicles,
            graph,
            last_tick,
            events,
            epoch,
            leader_pose,
            leader_vel,
            states,
            inputs,
            errors,
            references,
            links,
            leader_links,
            alive,
            filtered,
            connected,
            reserved
        }),
        layout!(TunnelBeacon {
            schema_version,
            flags,
            host,
            instance,
            seq,
            t_send_ns,
            echo_instance,
            echo_seq,
            echo_t_send_ns,
            echo_t_recv_ns,
            roles
        }),
    ]
}

/// The layout of the type called `name` (`SensorSample` or `cohort::SensorSample`).
pub fn layout_of(name: &str) -> Option<TypeLayout> {
    layouts()
        .into_iter()
        .find(|l| l.name == name || l.type_name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_layout_is_complete_and_has_no_implicit_padding() {
        for l in layouts() {
            let mut at = 0;
            for f in &l.fields {
                assert_eq!(f.offset, at, "{}.{} starts after a gap", l.name, f.name);
                at += f.ty.size();
            }
            assert_eq!(at, l.size, "{}: the fields do not fill the type", l.name);
            assert_eq!(l.align, 8, "{}", l.name);
            assert!(l.type_name.starts_with("cohort::"), "{}", l.type_name);
            assert_eq!(&l.type_name["cohort::".len()..], l.name);
        }
    }

    #[test]
    fn field_types_are_read_off_the_declarations() {
        let c = layout_of("cohort::Command").expect("Command");
        assert_eq!(c.size, 104);
        let dropped = c
            .fields
            .iter()
            .find(|f| f.name == "dropped")
            .expect("field");
        assert_eq!((dropped.offset, dropped.ty.text()), (88, "u64".to_string()));
        let a = layout_of("Applied").expect("Applied");
        let inputs = a.fields.iter().find(|f| f.name == "inputs").expect("field");
        assert_eq!(inputs.ty.text(), "f64[64][2]");
        assert_eq!(inputs.ty.size(), 1024);
        let e = layout_of("EventRecord").expect("EventRecord");
        assert_eq!(e.fields[0].ty, FieldType::Header);
        assert_eq!(e.fields[3].ty.text(), "u8[32]");
    }
}
