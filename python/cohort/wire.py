"""The wire contract as ctypes: every message type, built from ``schema.json``.

``schema.json`` is the output of ``cohort schema --json`` (a test of the repository keeps
the two equal), so the layouts here are cohort's own: each structure is checked against
the size, alignment and field offsets the schema gives when this module is imported.
"""

from __future__ import annotations

import ctypes
import json
from importlib import resources
from typing import Any, Dict, Type

_SCALARS = {
    "u8": ctypes.c_uint8,
    "u32": ctypes.c_uint32,
    "i32": ctypes.c_int32,
    "u64": ctypes.c_uint64,
    "f64": ctypes.c_double,
}


def load_schema() -> Dict[str, Any]:
    """The contract this package was built from (``cohort schema --json``)."""
    text = resources.files("cohort").joinpath("schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def build_types(schema: Dict[str, Any]) -> Dict[str, Type[ctypes.Structure]]:
    """One ``ctypes.Structure`` per message type of ``schema``, keyed by its name
    (``SensorSample``); each has the ``type_name()`` iceoryx2's bindings ask for."""
    built: Dict[str, Type[ctypes.Structure]] = {}
    for t in schema["types"]:
        fields = []
        for f in t["fields"]:
            base: Any = built["Header"] if f["scalar"] == "Header" else _SCALARS[f["scalar"]]
            for dim in reversed(f["dims"]):
                base = base * dim
            fields.append((f["name"], base))
        type_name = t["type_name"]
        cls = type(
            t["name"],
            (ctypes.Structure,),
            {
                "_fields_": fields,
                "type_name": staticmethod(lambda n=type_name: n),
                "__doc__": f"cohort's {type_name}: {t['size']} bytes.",
            },
        )
        check_layout(cls, t)
        built[t["name"]] = cls
    return built


def check_layout(cls: Type[ctypes.Structure], t: Dict[str, Any]) -> None:
    """Raises ``TypeError`` naming what differs between ``cls`` and the schema's ``t``."""
    problems = []
    if ctypes.sizeof(cls) != t["size"]:
        problems.append(f"size {ctypes.sizeof(cls)}, the schema says {t['size']}")
    if ctypes.alignment(cls) != t["align"]:
        problems.append(f"alignment {ctypes.alignment(cls)}, the schema says {t['align']}")
    for f in t["fields"]:
        descriptor = getattr(cls, f["name"], None)
        if descriptor is None:
            problems.append(f"no field {f['name']}")
        elif descriptor.offset != f["offset"] or descriptor.size != f["size"]:
            problems.append(
                f"field {f['name']} at {descriptor.offset} ({descriptor.size} bytes), "
                f"the schema says {f['offset']} ({f['size']} bytes)"
            )
    if problems:
        raise TypeError(f"{t['type_name']}: " + "; ".join(problems))


SCHEMA = load_schema()
TYPES = build_types(SCHEMA)
SCHEMA_VERSION: int = SCHEMA["schema_version"]
CONSTANTS: Dict[str, Any] = SCHEMA["constants"]

Header = TYPES["Header"]
SensorSample = TYPES["SensorSample"]
Command = TYPES["Command"]
LeaderSample = TYPES["LeaderSample"]
Broadcast = TYPES["Broadcast"]
Topology = TYPES["Topology"]
RunControl = TYPES["RunControl"]
Applied = TYPES["Applied"]
EventRecord = TYPES["EventRecord"]
ProcessExit = TYPES["ProcessExit"]
Hello = TYPES["Hello"]
Frame = TYPES["Frame"]

CONTROL = CONSTANTS["control"]
START: int = CONTROL["START"]
STOP: int = CONTROL["STOP"]
VEHICLE_LOST: int = CONTROL["VEHICLE_LOST"]


def check_against(schema: Dict[str, Any]) -> None:
    """Checks this module's structures against another ``cohort schema --json`` (say, of
    the ``cohort`` binary a run uses); raises ``TypeError`` on the first difference."""
    if schema["schema_version"] != SCHEMA_VERSION:
        raise TypeError(
            f"cohort speaks schema version {schema['schema_version']}, this package "
            f"version {SCHEMA_VERSION}: reinstall the package from the same checkout"
        )
    for t in schema["types"]:
        cls = TYPES.get(t["name"])
        if cls is None:
            raise TypeError(f"{t['type_name']}: unknown to this package")
        check_layout(cls, t)


if __name__ == "__main__":
    # `python -m cohort.wire SCHEMA.json`: check the structures against a schema file.
    import sys

    if len(sys.argv) != 2:
        print("usage: python -m cohort.wire SCHEMA.json  (the output of `cohort schema --json`)")
        sys.exit(2)
    with open(sys.argv[1], encoding="utf-8") as f:
        other = json.load(f)
    try:
        check_against(other)
    except TypeError as e:
        print(f"layout mismatch: {e}", file=sys.stderr)
        sys.exit(1)
    print(f"{len(other['types'])} types agree with {sys.argv[1]}")
