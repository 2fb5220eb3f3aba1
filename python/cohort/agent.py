"""`Agent`: one vehicle's controller in a cohort run, over iceoryx2's Python bindings.

It does what cohort's own agent process does (``runtime/src/tasks/agent.rs`` and
``AgentRole::command`` in ``engine/src/roles.rs``), in the same order, so that a law that
computes the same numbers yields the same run bit for bit:

1. join the run's iceoryx2 domain as node ``agent-<j>`` (iceoryx2's default config with
   cohort's prefix and root path), open the ports the contract lists, send the hello
   (the contract's key fields and fingerprint) and notify ``ready`` with the process
   index ``j`` every 0.5 s until ``START``; a welcome from the launcher that says the
   run is another one raises :class:`cohort.contract.ContractMismatch`;
2. per tick ``k`` (lockstep: every tick ``0..=N``, waiting for each sample of tick ``k``;
   realtime: on its own timer at ``agent_rate``, with the newest samples, or with
   ``[realtime] trigger = "sensor"`` at every ``trigger_stride``-th plant tick ``k``,
   from the plant's deadline of ``k`` on, as soon as its sensor sample of tick ``k`` is
   in and then as soon as the broadcasts of tick ``k`` of the neighbours it hears are,
   polling: a period whose sample has not come half a control period after the deadline
   is skipped, ``trigger_missed``, and one whose broadcasts are not all in by then goes
   with those that are): its own ``SensorSample``, then its ``Broadcast`` (a function
   of that state only), the leader's sample and the topology, the broadcasts of the
   neighbours the topology lets it hear, the command (link weights of the graph in
   force, ascending sender, loss model, link timeout) and its ``Command``;
3. wake the consumers that sleep (the run's wake flags), and poll politely itself
   (``sched_yield`` between polls, 20 us sleeps for the sensor trigger: a Python loop
   that spins starves a 2-core machine);
4. after ``STOP`` (the end of every run), leave.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import mmap
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import iceoryx2 as iox2
import numpy as np

from . import wire
from .contract import Contract, ContractError, ContractMismatch, differences
from .laws import LeaderLink, LeaderSample, Neighbour
from .links import LossyLink, fresh
from .safety import FILTER_IDLE, SafetyFilter, sensed_of
from .timing import LoopTimer

#: The realtime time origin is this long after START's send time (``START_LEAD_NS``).
START_LEAD_NS = 50_000_000
#: An agent's realtime loop starts this fraction of a plant period after each tick.
AGENT_PHASE = 0.25
#: How often a wait checks the control service for STOP, in polls.
STOP_CHECK_POLLS = 256
#: A wait that lasts this long says what it waits for (cohort's default --watchdog).
WATCHDOG_S = 10.0
#: Sensor trigger: the sleep between two polls of an inbox (a plant period is 1 ms; a yield
#: loop at SCHED_FIFO would keep the processes below it off this core for up to half a
#: control period).
TRIGGER_POLL_S = 20e-6


class Stopped(Exception):
    """The launcher sent STOP (or a signal arrived) before the run's end."""


def iceoryx2_root() -> str:
    """cohort's per-user iceoryx2 root: ``$COHORT_IOX2_ROOT``, else
    ``/tmp/cohort-<uid>/iceoryx2/`` (created private, as cohort does)."""
    env = os.environ.get("COHORT_IOX2_ROOT")
    if env:
        return env if env.endswith("/") else env + "/"
    base = f"/tmp/cohort-{os.getuid()}"
    try:
        os.mkdir(base, 0o700)
    except FileExistsError:
        pass
    return base + "/iceoryx2/"


def run_config(run_id: str):
    """iceoryx2's configuration of run ``run_id``'s domain (its file prefix and root)."""
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(f"cohort_{run_id}_")
    cfg.global_cfg.root_path = iox2.Path.new(iceoryx2_root())
    return cfg


def _remove_records(folder: str, prefix: str) -> None:
    """Removes a run's records from one of iceoryx2's folders: the files named with the
    run's prefix, and each node's sub-folder that held only such files."""
    try:
        entries = os.listdir(folder)
    except OSError:
        return
    for name in entries:
        path = os.path.join(folder, name)
        try:
            if name.startswith(prefix):
                os.remove(path)
            elif os.path.isdir(path):
                inner = [f for f in os.listdir(path) if f.startswith(prefix)]
                for f in inner:
                    os.remove(os.path.join(path, f))
                if inner:
                    os.rmdir(path)
        except OSError:
            pass


def remove_run_if_last(run_id: str) -> None:
    """What cohort's launcher removes at the end of a run, when no process of the run is
    alive any more (a controller started first whose launcher never came, an observer
    that outlived the run): this user's ``/dev/shm`` files of the run (iceoryx2's node
    counter, which it keeps by design, and the wake flags) and the run's records under
    iceoryx2's root folder."""
    cfg = run_config(run_id)
    try:
        states = iox2.Node.list(iox2.ServiceType.Ipc, cfg)
    except Exception:  # noqa: BLE001 - a failed listing keeps everything
        return
    if any(not isinstance(n, iox2.NodeState.Dead) for n in states):
        return
    prefix = f"cohort_{run_id}_"
    me = os.geteuid()
    for name in os.listdir("/dev/shm"):
        path = os.path.join("/dev/shm", name)
        try:
            if name.startswith(prefix) and os.stat(path).st_uid == me:
                os.remove(path)
        except OSError:
            pass
    root = iceoryx2_root()
    for folder in ("nodes", "services"):
        _remove_records(os.path.join(root, folder), prefix)


def _count(c: Dict[str, int], m: int) -> int:
    return c["per_vehicle"] * m + c["plus"]


def _service_pattern(suffix: str) -> str:
    parts = suffix.split("/")
    if len(parts) == 3 and parts[0] == "vehicle" and parts[1].isdigit():
        return f"vehicle/<j>/{parts[2]}"
    return suffix


class _Atomics:
    """A full fence and an atomic swap on a ``u32`` in shared memory, from libatomic
    (Python has neither): the wake-flag protocol needs both."""

    def __init__(self) -> None:
        path = ctypes.util.find_library("atomic") or "libatomic.so.1"
        try:
            lib = ctypes.CDLL(path)
            self._fence = lib.atomic_thread_fence
            self._fence.argtypes = [ctypes.c_int]
            self._xchg = lib.__atomic_exchange_4
            self._xchg.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int]
            self._xchg.restype = ctypes.c_uint32
            self.ok = True
        except (OSError, AttributeError):
            self.ok = False

    def fence(self) -> None:
        if self.ok:
            self._fence(5)  # memory_order_seq_cst

    def swap_to_zero(self, address: int) -> int:
        if self.ok:
            return int(self._xchg(address, 0, 5))
        value = ctypes.c_uint32.from_address(address)
        old = value.value
        value.value = 0
        return old


class WakeFlags:
    """The producer's half of cohort's wake protocol: after publishing, wake a consumer
    only if its flag says it sleeps (a notification nobody reads would fill its socket).
    This process never sleeps on an event, so nobody ever needs to wake it."""

    def __init__(self, shm_name: str, size: int, slot: int) -> None:
        fd = os.open("/dev/shm" + shm_name, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            if os.fstat(fd).st_size < size:
                os.ftruncate(fd, size)
            self._map = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        self._base = ctypes.addressof(ctypes.c_char.from_buffer(self._map))
        self._slot = slot
        self._atomics = _Atomics()

    def address(self, index: int) -> int:
        return self._base + self._slot * index

    def asleep(self, index: int) -> bool:
        """Fence, then take the flag (one notification per sleep)."""
        self._atomics.fence()
        address = self.address(index)
        if ctypes.c_uint32.from_address(address).value == 0:
            return False
        return self._atomics.swap_to_zero(address) != 0


def _cut(text: str, size: int) -> bytes:
    """``text`` as UTF-8, cut to at most ``size`` bytes on a character boundary."""
    data = text.encode("utf-8")
    while len(data) > size:
        text = text[:-1]
        data = text.encode("utf-8")
    return data


def _wake_index(who: str) -> int:
    indices = wire.CONSTANTS["process_index"]
    if who in indices:
        return int(indices[who])
    if who.startswith("vehicle/"):
        return int(who.split("/")[1])
    raise ValueError(f"unknown wake name {who!r}")


class _Inbox:
    """A subscriber and the newest sample it received (copied out of shared memory)."""

    def __init__(self, sub, cls, name: str) -> None:
        self.sub = sub
        self.cls = cls
        self.size = ctypes.sizeof(cls)
        self.name = name
        self.latest = None

    def _take(self) -> bool:
        sample = self.sub.receive()
        if sample is None:
            return False
        value = self.cls()
        ctypes.memmove(ctypes.addressof(value), sample.payload_ptr, self.size)
        sample.delete()
        self.latest = value
        return True

    def poll_exact(self, k: int) -> bool:
        """Lockstep: receives up to tick ``k``; whether tick ``k``'s sample is in."""
        while True:
            v = self.latest
            if v is not None and v.header.tick >= k:
                if v.header.tick != k:
                    raise RuntimeError(
                        f"protocol violation on {self.name}: expected tick {k}, "
                        f"received tick {v.header.tick}"
                    )
                return True
            if not self._take():
                return False

    def poll_newest(self) -> bool:
        """Realtime: takes every sample waiting; whether any sample is held."""
        while self._take():
            pass
        return self.latest is not None


@dataclass
class RunStats:
    """What one run of an :class:`Agent` did."""

    ticks: int = 0
    wall_s: float = 0.0
    dropped: int = 0
    stale: int = 0
    misses: int = 0
    #: Sensor trigger: periods skipped because their sensor sample did not come in time.
    trigger_missed: int = 0
    commands: int = 0
    notes: List[str] = field(default_factory=list)

    @property
    def ticks_per_s(self) -> float:
        return self.ticks / self.wall_s if self.wall_s > 0 else 0.0


class Agent:
    """Vehicle ``contract.vehicle``'s controller in run ``contract.run_id``, computing its
    commands with ``law`` (see :mod:`cohort.laws` for the interface)."""

    def __init__(
        self,
        contract: Contract,
        law,
        realtime: Optional[bool] = None,
        start_timeout: float = 120.0,
        log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
    ) -> None:
        if contract.run_id is None:
            raise ValueError("the contract names no run id")
        self.c = contract
        self.law = law
        self.realtime = (contract.mode == "realtime") if realtime is None else realtime
        self.start_timeout = start_timeout
        self.log = log
        self.run_id = contract.run_id
        self.j = contract.vehicle
        self.m = contract.vehicles
        self.stats = RunStats()
        j = self.j
        self.links = {
            i: LossyLink(j, i, contract.loss_of(i).delay_ticks, contract.loss_of(i).drop)
            for i in contract.hears
        }
        self.leader_link = None
        if contract.hears_leader:
            l = contract.loss_of(0)
            self.leader_link = LossyLink(j, 0, l.delay_ticks, l.drop)
        # Per graph: {i: a_ji} and b_j.
        self.graphs = [(dict(g.neighbours), g.leader_weight) for g in contract.graphs]
        # `[safety]`: the law's command goes through the filter, as cohort's agents do
        # (None: off; a caller may set it to None to leave the law's command as it is).
        # A filter this package cannot reproduce is the contract's fault, said in one line.
        try:
            self.safety: Optional[SafetyFilter] = SafetyFilter.from_contract(
                contract.raw["vehicle"]
            )
        except ValueError as e:
            raise ContractError(str(e)) from None
        self.filtered = FILTER_IDLE
        self._stop_requested = False
        self._stop_seen = False

    # -- joining the run -------------------------------------------------------------

    def _settings(self, suffix: str) -> Dict[str, object]:
        pattern = _service_pattern(suffix)
        for s in wire.SCHEMA["publish_subscribe"]:
            if s["name"] == pattern:
                return s
        raise KeyError(f"no service {pattern} in the schema")

    def _pubsub(self, suffix: str, cls):
        s = self._settings(suffix)
        overflow = bool(s["safe_overflow_realtime" if self.realtime else "safe_overflow_lockstep"])
        return (
            self.node.service_builder(iox2.ServiceName.new(f"cohort/{self.run_id}/{suffix}"))
            .publish_subscribe(cls)
            .max_publishers(int(s["max_publishers"]))
            .max_subscribers(_count(s["max_subscribers"], self.m))
            .max_nodes(_count(s["max_nodes"], self.m))
            .subscriber_max_buffer_size(int(s["subscriber_max_buffer_size"]))
            .subscriber_max_borrowed_samples(int(s["subscriber_max_borrowed_samples"]))
            .history_size(int(s["history_size"]))
            .enable_safe_overflow(overflow)
            .open_or_create_with_attributes(self._verifier)
        )

    def _inbox(self, suffix: str, cls, buffer: int) -> _Inbox:
        sub = self._pubsub(suffix, cls).subscriber_builder().buffer_size(buffer).create()
        self._ports.append(sub)
        return _Inbox(sub, cls, f"cohort/{self.run_id}/{suffix}")

    def _publisher(self, suffix: str, cls):
        p = (
            self._pubsub(suffix, cls)
            .publisher_builder()
            .max_loaned_samples(1)
            .backpressure_strategy(iox2.BackpressureStrategy.RetryUntilDelivered)
            .create()
        )
        self._ports.append(p)
        return p

    def _notifier(self, suffix: str):
        e = wire.SCHEMA["events"]["settings"]
        event = (
            self.node.service_builder(iox2.ServiceName.new(f"cohort/{self.run_id}/{suffix}"))
            .event()
            .max_notifiers(_count(e["max_notifiers"], self.m))
            .max_listeners(int(e["max_listeners"]))
            .max_nodes(_count(e["max_nodes"], self.m))
            .event_id_max_value(int(e["event_id_max_value"]))
            .open_or_create_with_attributes(self._verifier)
        )
        n = event.notifier_builder().create()
        self._ports.append(n)
        return n

    def _buffer(self, suffix: str) -> int:
        name = f"cohort/{self.run_id}/{suffix}"
        for p in self.c.ports:
            # Below the contract's own run id (the run joined may be another: --run-id).
            tail = p["service"].split("/", 2)[-1]
            if tail == suffix and p.get("buffer_size"):
                return int(p["buffer_size"])
        raise KeyError(f"the contract has no subscriber on {name} (is it for run {self.run_id}?)")

    def _config(self):
        return run_config(self.run_id)

    def open(self) -> None:
        """Joins the run and opens every port (subscribers first), as the contract says."""
        cfg = self._config()
        self.node = (
            iox2.NodeBuilder.new()
            .name(iox2.NodeName.new(self.c.node_name))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .config(cfg)
            .create(iox2.ServiceType.Ipc)
        )
        self._verifier = iox2.AttributeVerifier.new().require(
            iox2.AttributeKey.new(wire.SCHEMA["iceoryx2"]["attribute_key"]),
            iox2.AttributeValue.new(str(wire.SCHEMA_VERSION)),
        )
        self._ports: List[object] = []
        j = self.j
        # The handshake's services first (they are the same in either mode): a contract
        # of another run can still be told so when a later service will not open.
        self.welcome = self._inbox(f"vehicle/{j}/welcome", wire.Hello, self._buffer(f"vehicle/{j}/welcome"))
        self.hello_pub = self._publisher(f"vehicle/{j}/hello", wire.Hello)
        self.control = self._inbox("control", wire.RunControl, self._buffer("control"))
        self.ready = self._notifier("ready")
        self.neighbours = {
            i: self._inbox(f"vehicle/{i}/broadcast", wire.Broadcast, self._buffer(f"vehicle/{i}/broadcast"))
            for i in self.c.hears
        }
        self.broadcast_pub = self._publisher(f"vehicle/{j}/broadcast", wire.Broadcast)
        self.command_pub = self._publisher(f"vehicle/{j}/command", wire.Command)
        self.sensor = self._inbox(f"vehicle/{j}/sensor", wire.SensorSample, self._buffer(f"vehicle/{j}/sensor"))
        self.leader = self._inbox("leader", wire.LeaderSample, self._buffer("leader"))
        self.topology = self._inbox("topology", wire.Topology, self._buffer("topology"))
        self.lost = self._inbox("vehicle-lost", wire.RunControl, self._buffer("vehicle-lost"))
        self.dead = 0
        flags = wire.SCHEMA["wake_flags"]
        self.flags = WakeFlags(
            flags["shm_name"].replace("<run-id>", self.run_id), int(flags["size"]), int(flags["slot"])
        )
        self.broadcast_wakes = [
            (_wake_index(w), self._notifier(f"wake/{w}")) for w in self.c.broadcast_wakes
        ]
        self.command_wakes = [
            (_wake_index(w), self._notifier(f"wake/{w}")) for w in self.c.command_wakes
        ]
        self._wake_id = iox2.EventId.new(0)

    def close(self) -> None:
        """Leaves the run: every port, then the node; the last one out (a controller
        started first whose launcher never came) removes the run's files."""
        for p in reversed(getattr(self, "_ports", [])):
            p.delete()
        self._ports = []
        if getattr(self, "node", None) is not None:
            self.node = None
            self._remove_domain_if_last()

    def _remove_domain_if_last(self) -> None:
        remove_run_if_last(self.run_id)

    # -- the handshake ---------------------------------------------------------------

    def _control_command(self) -> Optional[int]:
        """The newest control command waiting, if any (STOP wins, and is remembered)."""
        seen = None
        while self.control._take():
            cmd = self.control.latest.command
            if seen != wire.STOP:
                seen = cmd
        if seen == wire.STOP:
            self._stop_seen = True
        return seen

    def said(self) -> Dict[str, object]:
        """What this process's hello says: the contract's key fields and fingerprint."""
        # As the contract document says it (a caller may have changed the dataclass).
        v = self.c.raw["vehicle"]
        return {
            "scenario": v["scenario_name"],
            "vehicle": int(v["vehicle"]),
            "mode": v["mode"],
            "ticks": int(v["ticks"]),
            "run_id": v.get("run_id"),
            "fingerprint": self.c.fingerprint,
        }

    def hello(self) -> "wire.Hello":
        """The ``Hello`` message of :meth:`said` (texts cut to their fields, as UTF-8)."""
        s = self.said()
        empty = wire.Hello()
        scenario = _cut(str(s["scenario"]), len(empty.scenario))
        run_id = _cut(str(s["run_id"] or ""), len(empty.run_id))
        modes = wire.CONSTANTS["hello_mode"]
        return wire.Hello(
            header=self._header(0, 0.0),
            vehicle=self.j,
            mode=modes[str(s["mode"])],
            fingerprint=int(s["fingerprint"]),
            ticks=int(s["ticks"]),
            scenario_len=len(scenario),
            run_id_len=len(run_id),
            scenario=(ctypes.c_uint8 * len(empty.scenario))(*scenario),
            run_id=(ctypes.c_uint8 * len(empty.run_id))(*run_id),
        )

    def _check_welcome(self) -> None:
        """Raises :class:`ContractMismatch` if a welcome says the run is another one."""
        modes = {v: k for k, v in wire.CONSTANTS["hello_mode"].items()}
        while self.welcome._take():
            w = self.welcome.latest
            ours = {
                "scenario": bytes(w.scenario[: w.scenario_len]).decode("utf-8", "replace"),
                "vehicle": int(w.vehicle),
                "mode": modes.get(int(w.mode), f"mode {w.mode}"),
                "ticks": int(w.ticks),
                "run_id": bytes(w.run_id[: w.run_id_len]).decode("utf-8", "replace") or None,
                "fingerprint": int(w.fingerprint),
            }
            covers = self.c.raw["vehicle"]["fingerprint"]["covers"]
            what = differences(self.said(), ours, covers)
            if what is not None:
                raise ContractMismatch(what)

    def explain_refusal(self, timeout: float = 1.0) -> None:
        """After a port would not open: sends the hello and waits up to ``timeout`` s for
        the launcher's welcome; raises :class:`ContractMismatch` if it says the contract
        is another run's (the likely cause), else returns."""
        if getattr(self, "hello_pub", None) is None:
            return
        self.hello_pub.send_copy(self.hello())
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._check_welcome()
            time.sleep(0.005)

    def wait_start(self) -> "wire.RunControl":
        """Sends the hello and notifies ready (event id ``j``) every 0.5 s until START;
        returns START. Raises :class:`ContractMismatch` on a welcome of another run."""
        ready_id = iox2.EventId.new(self.j)
        deadline = time.monotonic() + self.start_timeout
        last = 0.0
        hello = self.hello()
        while True:
            now = time.monotonic()
            if now - last >= 0.5:
                # The hello first: the launcher counts the ready only with it.
                self.hello_pub.send_copy(hello)
                self.ready.notify_with_custom_event_id(ready_id)
                last = now
            self._check_welcome()
            while self.control._take():
                msg = self.control.latest
                if msg.command == wire.START:
                    return msg
                if msg.command == wire.STOP:
                    raise Stopped("the launcher stopped the run before its start")
            if self._stop_requested:
                raise Stopped("stopped by a signal before the start")
            if now > deadline:
                raise TimeoutError(
                    f"no START from run {self.run_id} within {self.start_timeout:.0f} s "
                    f"(is `cohort run ... --external agent:{self.j} --run-id {self.run_id}` started?)"
                )
            time.sleep(0.0002)

    # -- waiting ---------------------------------------------------------------------

    def _wait(self, what: Callable[[], str], ready: Callable[[], bool]) -> None:
        """Lockstep: polls ``ready`` until it holds, yielding the CPU between polls;
        checks for STOP now and then, and says what it waits for after a long wait."""
        if ready():
            return
        started = time.monotonic()
        reported = False
        polls = 0
        while not ready():
            os.sched_yield()
            polls += 1
            if polls % STOP_CHECK_POLLS == 0:
                if self._stop_requested or self._control_command() == wire.STOP:
                    raise Stopped(f"stopped while waiting for {what()}")
                if not reported and time.monotonic() - started > WATCHDOG_S:
                    reported = True
                    self.log(f"cohort-wait: agent-{self.j} waited {WATCHDOG_S:.0f} s for {what()}")

    def _dead_now(self) -> int:
        while self.lost._take():
            msg = self.lost.latest
            if msg.command == wire.VEHICLE_LOST and 1 <= msg.arg <= 64:
                self.dead |= 1 << (msg.arg - 1)
        return self.dead

    # -- one tick --------------------------------------------------------------------

    def _publish(self, publisher, msg, wakes) -> None:
        publisher.send_copy(msg)
        for index, notifier in wakes:
            if self.flags.asleep(index):
                notifier.notify_with_custom_event_id(self._wake_id)

    def _header(self, k: int, t: float) -> "wire.Header":
        return wire.Header(
            schema_version=wire.SCHEMA_VERSION,
            source=self.j,
            tick=k,
            sim_time=t,
            send_time_ns=time.clock_gettime_ns(time.CLOCK_MONOTONIC),
        )

    def _hears(self, topo) -> List[int]:
        """The senders whose broadcasts the topology in force lets ``j`` hear."""
        j = self.j
        row = topo.links[j - 1]
        return [
            i
            for i in self.graphs[topo.graph][0]
            if row >> (i - 1) & 1 and topo.alive >> (i - 1) & 1
        ]

    def command(
        self, k: int, own: np.ndarray, topo, sensed: Sequence[Tuple[float, float]] = ()
    ) -> Tuple[Tuple[float, float], List[float]]:
        """``AgentRole::command``: the command of tick ``k`` and the law's recorded values
        as they were at ``t_k``; the law advances by one control period. With the safety
        filter on, the law's command goes through it with ``sensed`` (the sensor
        sample's relative look-ahead points); :attr:`filtered` says what it did."""
        j = self.j
        self.filtered = FILTER_IDLE
        extras = list(self.law.extras()) + [0.0] * wire.CONSTANTS["extras_len"]
        extras = extras[: wire.CONSTANTS["extras_len"]]
        if not topo.alive >> (j - 1) & 1:
            return (0.0, 0.0), extras
        weights, b = self.graphs[topo.graph]
        row = topo.links[j - 1]
        max_age = self.c.link_timeout_ticks
        seed = self.c.seed
        heard: List[Neighbour] = []
        for i, link in self.links.items():
            w = weights.get(i)
            if w is not None and not (row >> (i - 1) & 1 and topo.alive >> (i - 1) & 1):
                w = None
            sent = None
            if w is not None:
                msg = self.neighbours[i].latest
                if msg is not None and fresh(max_age, msg.header.tick, k):
                    sent = (msg.header.tick, tuple(msg.values))
                else:
                    self.stats.stale += 1
            values = link.step(seed, k, sent)
            if values is not None and w is not None:
                heard.append(Neighbour(w, values))
        leader = None
        if self.leader_link is not None:
            sent = None
            if b > 0.0 and topo.leader_links >> (j - 1) & 1:
                msg = self.leader.latest
                if msg is not None and fresh(max_age, msg.header.tick, k):
                    sample = LeaderSample(
                        msg.header.sim_time, tuple(msg.pose), tuple(msg.vel), tuple(msg.acc)
                    )
                    sent = (msg.header.tick, sample)
                else:
                    self.stats.stale += 1
            held = self.leader_link.step(seed, k, sent)
            if held is not None:
                leader = LeaderLink(b, held)
        u = self.law.step(own, leader, heard, self.c.control_period)
        u = (float(u[0]), float(u[1]))
        if self.safety is not None:
            u, self.filtered = self.safety.filter(own, u, sensed, self.c.control_period)
        return u, extras

    def _act(self, k: int, t: float, own: np.ndarray, topo, sensed) -> None:
        u, extras = self.command(k, own, topo, sensed)
        dropped = sum(l.dropped for l in self.links.values())
        if self.leader_link is not None:
            dropped += self.leader_link.dropped
        msg = wire.Command(
            header=self._header(k, t),
            vehicle=self.j,
            kind=self.c.command_kind,
            input=(ctypes.c_double * 2)(*u),
            extras=(ctypes.c_double * len(extras))(*extras),
            dropped=dropped + self.stats.stale,
            filter=self.filtered,
        )
        self._publish(self.command_pub, msg, self.command_wakes)
        self.stats.commands += 1

    def _broadcast(self, k: int, t: float, own: np.ndarray) -> None:
        values = self.law.broadcast(own)
        msg = wire.Broadcast(
            header=self._header(k, t),
            vehicle=self.j,
            reserved=0,
            values=(ctypes.c_double * 4)(*values),
        )
        self._publish(self.broadcast_pub, msg, self.broadcast_wakes)

    def lockstep_tick(self, k: int) -> None:
        """One lockstep tick ``k``: every sample waited for, in cohort's order."""
        sensor = self.sensor
        self._wait(lambda: f"sensor sample {k}", lambda: sensor.poll_exact(k))
        s = sensor.latest
        own = np.frombuffer(s.state, dtype=np.float64)
        t = s.header.sim_time
        self._broadcast(k, t, own)
        leader, topology = self.leader, self.topology
        self._wait(
            lambda: f"the leader's sample and the topology of tick {k}",
            lambda: leader.poll_exact(k) & topology.poll_exact(k),
        )
        topo = topology.latest
        hears = self._hears(topo)

        def neighbours_in() -> bool:
            ok = True
            dead = None
            for i, inbox in self.neighbours.items():
                if not inbox.poll_exact(k) and i in hears:
                    if dead is None:
                        dead = self._dead_now()
                    if not dead >> (i - 1) & 1:
                        ok = False
            return ok

        self._wait(lambda: f"the broadcasts of {hears} at tick {k}", neighbours_in)
        self._act(k, t, own, topo, sensed_of(s))

    # -- the run ---------------------------------------------------------------------

    def _install_signals(self) -> None:
        def on_signal(signum, frame):  # noqa: ARG001
            self._stop_requested = True

        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, on_signal)

    def run(self) -> RunStats:
        """The whole life: join, hand-shake, every tick, wait for STOP, leave."""
        self._install_signals()
        try:
            self.open()
        except Exception:
            try:
                self.explain_refusal()
            finally:
                self.close()
            raise
        try:
            # Ready only when the first deadline can be met: locking memory faults every
            # page in (tens of ms), which after START would eat the run's 50 ms lead.
            if self.realtime:
                self._realtime_scheduling()
            start = self.wait_start()
            began = time.monotonic()
            if self.realtime:
                self._realtime(start)
            else:
                for k in range(self.c.ticks + 1):
                    if self._stop_requested:
                        raise Stopped(f"stopped by a signal at tick {k}")
                    self.lockstep_tick(k)
                self.stats.ticks = self.c.ticks + 1
            self.stats.wall_s = time.monotonic() - began
            if self.realtime:
                self._write_timing()
            if not self._stop_seen:
                self._await_stop(10.0)
        finally:
            self.close()
        return self.stats

    def _await_stop(self, timeout: float) -> None:
        """Keeps the ports up until the launcher's STOP (consumers read at their pace)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self._stop_requested:
            if self._control_command() == wire.STOP:
                return
            time.sleep(0.001)
        self.stats.notes.append(f"no STOP within {timeout:.0f} s after the last tick")

    def _realtime_scheduling(self) -> None:
        """Realtime: the scheduling cohort's agents take, ``SCHED_FIFO`` at the
        contract's priority with memory locked, where the user may (else a note)."""
        self.sched = {
            "fifo": False,
            "priority": None,
            "fifo_error": None,
            "cpus_requested": None,
            "cpus_granted": False,
            "cpus_error": None,
            "memory_locked": False,
            "memory_lock_error": None,
        }
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.c.realtime_priority))
        except (PermissionError, OSError, AttributeError) as e:
            self.stats.notes.append(f"SCHED_FIFO refused ({e}): timing is the default scheduler's")
            self.sched["fifo_error"] = str(e)
            return
        self.sched.update(fifo=True, priority=self.c.realtime_priority)
        libc = ctypes.CDLL(None, use_errno=True)
        mcl_current, mcl_future = 1, 2
        if libc.mlockall(mcl_current | mcl_future) != 0:
            errno = ctypes.get_errno()
            self.stats.notes.append(f"mlockall refused (errno {errno})")
            self.sched["memory_lock_error"] = os.strerror(errno)
        else:
            self.sched["memory_locked"] = True

    def _realtime(self, start) -> None:
        """On a timer at ``agent_rate`` from the run's time origin, with the newest
        samples, until STOP (``trigger = "sensor"``: :meth:`_triggered`)."""
        if self.c.trigger == "sensor":
            self._triggered(start)
            if self.stats.trigger_missed:
                self.stats.notes.append(
                    f"{self.stats.trigger_missed} periods skipped, their sensor sample late "
                    "(trigger_missed)"
                )
            return
        origin = start.header.send_time_ns + START_LEAD_NS
        plant_period = 1e9 / self.c.plant_rate
        period = max(1, round(1e9 / self.c.agent_rate))
        first = origin + int(AGENT_PHASE * plant_period)
        gather = period // 5
        self.timer = LoopTimer(self.c.node_name, self.c.agent_rate, origin)
        for _, deadline in self._periods(first, period):
            if not self.sensor.poll_newest():
                continue
            s = self.sensor.latest
            k = s.header.tick
            t = s.header.sim_time
            own = np.frombuffer(s.state, dtype=np.float64)
            self._broadcast(k, t, own)
            if not self._sleep_until(deadline + gather):
                return
            self.leader.poll_newest()
            if not self.topology.poll_newest():
                continue
            for inbox in self.neighbours.values():
                inbox.poll_newest()
            self._measure(k, s, self.topology.latest)
            self._act(k, t, own, self.topology.latest, sensed_of(s))
            self.stats.ticks += 1

    def _triggered(self, start) -> None:
        """``trigger = "sensor"``: control tick ``k = n * trigger_stride`` from the plant's
        deadline of tick ``k`` on (the run's time origin + ``k`` plant periods): as soon as
        its own sensor sample of tick ``k`` (or later) is in, the broadcast; as soon as the
        broadcasts of tick ``k`` of every neighbour it hears (the topology in force, not
        lost) are in, the command with the newest samples, until STOP. By the deadline +
        half a control period a period whose sample has not come is skipped
        (``trigger_missed``), and the command goes with the broadcasts there are.

        It polls (short sleeps): this process never sleeps on an iceoryx2 event, so the
        plant's publisher does not wake it (see :class:`WakeFlags`)."""
        origin = start.header.send_time_ns + START_LEAD_NS
        stride = max(1, int(self.c.trigger_stride))
        plant_period = 1e9 / self.c.plant_rate
        period = stride * plant_period
        ticks = self.c.ticks
        self.timer = LoopTimer(self.c.node_name, self.c.plant_rate / stride, origin)
        sensor = self.sensor
        for n, deadline in self._periods(origin, period):
            k = min(n * stride, ticks)
            give_up = deadline + round(period / 2)

            def sensed() -> bool:
                return sensor.poll_newest() and sensor.latest.header.tick >= k

            came = self._poll_until(give_up, sensed)
            if came is None:
                return
            if not came:
                self.stats.trigger_missed += 1
                continue
            s = sensor.latest
            t = s.header.sim_time
            own = np.frombuffer(s.state, dtype=np.float64)
            self._broadcast(s.header.tick, t, own)

            def inputs_in() -> bool:
                self.leader.poll_newest()
                if not self.topology.poll_newest():
                    return False
                hears = self._hears(self.topology.latest)
                ok = True
                dead = None
                for i, inbox in self.neighbours.items():
                    inbox.poll_newest()
                    v = inbox.latest
                    if (v is None or v.header.tick < k) and i in hears:
                        if dead is None:
                            dead = self._dead_now()
                        if not dead >> (i - 1) & 1:
                            ok = False
                return ok

            if self._poll_until(give_up, inputs_in) is None:
                return
            if self.topology.latest is None:
                continue
            self._measure(s.header.tick, s, self.topology.latest)
            self._act(s.header.tick, t, own, self.topology.latest, sensed_of(s))
            self.stats.ticks += 1

    def _periods(self, first: int, period: float) -> Iterator[Tuple[int, int]]:
        """The periods of a realtime loop, ``period`` ns apart from ``first`` on: sleeps
        to each one's deadline, notes the wake-up in the loop's timer and yields ``(n,
        deadline)``, until STOP or a signal. After an overrun it goes on with the newest
        period whose deadline has come (the skipped ones counted in ``misses``)."""
        n = 0
        while True:
            now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
            if now > first + (n + 1) * period:
                newest = int((now - first) // period)
                self.stats.misses += newest - n
                n = newest
            deadline = first + round(n * period)
            if not self._sleep_until(deadline):
                return
            self.timer.wake(time.clock_gettime_ns(time.CLOCK_MONOTONIC), deadline)
            if self._control_command() == wire.STOP:
                return
            yield n, deadline
            n += 1

    def _poll_until(self, give_up_ns: int, ready: Callable[[], bool]) -> Optional[bool]:
        """Sensor trigger: polls ``ready`` (short sleeps between polls) until it holds,
        ``True``, or ``give_up_ns`` of ``CLOCK_MONOTONIC`` has passed, ``False``;
        ``None`` on a signal."""
        while True:
            if ready():
                return True
            if self._stop_requested:
                return None
            if time.clock_gettime_ns(time.CLOCK_MONOTONIC) >= give_up_ns:
                return False
            time.sleep(TRIGGER_POLL_S)

    def _measure(self, k: int, own, topo) -> None:
        """Realtime: the age of every sample this period uses, as cohort's agents
        measure it (own state, the leader when its link is in force, each neighbour
        heard), and whether it was fresh enough to use."""
        now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        me = f"vehicle/{self.j}"
        self.timer.link(f"plant -> {me}", now - own.header.send_time_ns, True)
        max_age = self.c.link_timeout_ticks

        def use(name: str, msg) -> None:
            if msg is None:
                self.timer.link(name, None, False)
            else:
                fresh_enough = fresh(max_age, msg.header.tick, k)
                self.timer.link(name, now - msg.header.send_time_ns, fresh_enough)

        if self.graphs[topo.graph][1] > 0.0 and topo.leader_links >> (self.j - 1) & 1:
            use(f"leader -> {me}", self.leader.latest)
        for i in self._hears(topo):
            use(f"vehicle/{i} -> {me}", self.neighbours[i].latest)

    def _write_timing(self) -> None:
        """Realtime, when the contract names a report file: the loop's timing report."""
        timer = getattr(self, "timer", None)
        if self.c.timing_report is None or timer is None:
            return
        try:
            notes = {}
            if self.stats.trigger_missed:
                notes["trigger_missed"] = self.stats.trigger_missed
            timer.write(self.c.timing_report, self.stats.misses, self.sched, notes)
        except OSError as e:
            self.stats.notes.append(f"no timing report ({e.strerror or e})")

    def _sleep_until(self, deadline_ns: int) -> bool:
        """Sleeps to ``deadline_ns`` of ``CLOCK_MONOTONIC`` (coarse sleep, then a yield
        loop for the last fraction of a millisecond); ``False`` on a signal."""
        while True:
            left = deadline_ns - time.clock_gettime_ns(time.CLOCK_MONOTONIC)
            if self._stop_requested:
                return False
            if left <= 0:
                return True
            # The kernel's timer is late by tens of us: sleep to just before, then
            # yield the rest.
            if left > 150_000:
                time.sleep((left - 100_000) / 1e9)
            else:
                os.sched_yield()
