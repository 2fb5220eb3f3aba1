"""`Observer`: watch a live cohort run from outside, without taking a vehicle's place.

The run's recorder publishes every tick it writes as a :class:`cohort.wire.Frame` on
``cohort/<run-id>/observe/frame`` and every ``events.csv`` row as an
:class:`cohort.wire.EventRecord` on ``cohort/<run-id>/observe/events``. Both services
have slots for observers alone (``OBSERVERS`` in the schema) and overwrite their oldest
sample, so an observer that reads slowly, stops reading or dies misses frames but never
holds the run. An observer only opens these two services (never creates them: a service
that does not exist means no live run of that id) and publishes nothing.

``python -m cohort.examples.watch RUN_ID`` prints a line per second of a live run.
"""

from __future__ import annotations

import ctypes
import sys
import time
from typing import List, Optional, Tuple

import iceoryx2 as iox2

from . import wire
from .agent import remove_run_if_last, run_config

#: Subscribers each ``observe/*`` service has room for.
OBSERVERS: int = wire.CONSTANTS["observers"]
#: An observer's node name (a run may start with observers already waiting for it).
OBSERVER_NODE: str = wire.CONSTANTS["observer_node"]


def _settings(pattern: str):
    for s in wire.SCHEMA["publish_subscribe"]:
        if s["name"] == pattern:
            return s
    raise KeyError(f"no service {pattern} in the schema")


class NoRun(Exception):
    """No live run of that id has its observer services up (yet)."""


class Observer:
    """Run ``run_id`` as its recorder writes it: :meth:`frames` and :meth:`events` return
    what came since the last call, oldest first."""

    def __init__(self, run_id: str, frame_buffer: int = 16) -> None:
        self.run_id = run_id
        self.frame_buffer = frame_buffer
        self.node = None
        self._ports: List[object] = []
        self.last_frame: Optional["wire.Frame"] = None

    def _open_service(self, suffix: str, cls):
        s = _settings(suffix)
        # Opening, an observer's limits are lower bounds: one publisher, its own slot, its
        # own node; the overflow and the payload must be the service's.
        return (
            self.node.service_builder(iox2.ServiceName.new(f"cohort/{self.run_id}/{suffix}"))
            .publish_subscribe(cls)
            .max_publishers(1)
            .max_subscribers(1)
            .max_nodes(1)
            .subscriber_max_buffer_size(1)
            .subscriber_max_borrowed_samples(int(s["subscriber_max_borrowed_samples"]))
            .history_size(int(s["history_size"]))
            .enable_safe_overflow(bool(s["safe_overflow_lockstep"]))
            .open_with_attributes(self._verifier)
        )

    def open(self, timeout: float = 30.0) -> None:
        """Joins the run's domain and subscribes to its ``observe/*`` services, waiting up
        to ``timeout`` seconds for the run to create them; :class:`NoRun` after that."""
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(OBSERVER_NODE))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .config(run_config(self.run_id))
            .create(iox2.ServiceType.Ipc)
        )
        self._verifier = iox2.AttributeVerifier.new().require(
            iox2.AttributeKey.new(wire.SCHEMA["iceoryx2"]["attribute_key"]),
            iox2.AttributeValue.new(str(wire.SCHEMA_VERSION)),
        )
        deadline = time.monotonic() + timeout
        while True:
            try:
                frames = self._open_service("observe/frame", wire.Frame)
                events = self._open_service("observe/events", wire.EventRecord)
                break
            except iox2.PublishSubscribeOpenError as e:
                if "DoesNotExist" not in str(e) or time.monotonic() > deadline:
                    self.close()
                    if "DoesNotExist" in str(e):
                        raise NoRun(
                            f"no live run {self.run_id!r} on this host (its recorder's "
                            f"observe/frame did not appear within {timeout:.0f} s)"
                        ) from None
                    raise
                time.sleep(0.05)
        limit = int(_settings("observe/frame")["subscriber_max_buffer_size"])
        try:
            self._frames = frames.subscriber_builder().buffer_size(min(self.frame_buffer, limit)).create()
            self._ports.append(self._frames)
            self._events = events.subscriber_builder().buffer_size(
                int(_settings("observe/events")["subscriber_max_buffer_size"])
            ).create()
            self._ports.append(self._events)
        except iox2.SubscriberCreateError as e:
            self.close()
            raise RuntimeError(
                f"run {self.run_id}: no observer slot left ({OBSERVERS} observers at most): {e}"
            ) from None

    @staticmethod
    def _drain(sub, cls) -> list:
        out = []
        size = ctypes.sizeof(cls)
        while True:
            sample = sub.receive()
            if sample is None:
                return out
            value = cls()
            ctypes.memmove(ctypes.addressof(value), sample.payload_ptr, size)
            sample.delete()
            out.append(value)

    def frames(self) -> List["wire.Frame"]:
        """The frames that came since the last call (at most the buffer's worth: older
        ones were overwritten)."""
        got = self._drain(self._frames, wire.Frame)
        if got:
            self.last_frame = got[-1]
        return got

    def events(self) -> List[Tuple[int, str, str]]:
        """``(tick, kind, detail)`` of each ``events.csv`` row written since the last call."""
        out = []
        for e in self._drain(self._events, wire.EventRecord):
            kind = bytes(e.kind[: e.kind_len]).decode("utf-8")
            detail = bytes(e.detail[: e.detail_len]).decode("utf-8")
            out.append((int(e.header.tick), kind, detail))
        return out

    def ended(self) -> bool:
        """Whether the last frame seen is the run's last tick."""
        f = self.last_frame
        return f is not None and f.header.tick >= f.last_tick

    def close(self) -> None:
        """Leaves the run (its ports, then its node); the last one out of a run that has
        ended removes the run's files, as cohort's launcher would have."""
        for p in reversed(self._ports):
            p.delete()
        self._ports = []
        if self.node is not None:
            self.node = None
            remove_run_if_last(self.run_id)
