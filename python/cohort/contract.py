"""One vehicle's part of a run: what ``cohort schema --json --scenario S --vehicle J``
prints and ``cohort run --external agent:J`` writes to ``<run>/external/agent-J.json``.

It carries everything a foreign agent needs to act exactly as cohort's own: the law and
its gains, the formation offset, the link weights of every graph in the order the
neighbour terms are summed, the loss model, the link timeout, the control period, what
starts a realtime control step (``trigger``: the agent's own timer or the plant's sensor
sample) and the services with their buffer sizes; and its fingerprint, which
:class:`cohort.agent.Agent` sends in its hello so that the launcher refuses a contract of
another run (:func:`differences` words what differs, as the launcher does).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple


class ContractError(Exception):
    """A contract that cannot be had: a missing or unreadable file, a document that is
    not a vehicle's contract, a ``cohort schema`` that failed. The message is one line."""


class ContractMismatch(Exception):
    """The launcher's welcome says the run is not the one this contract is for; the
    message names what differs (the launcher prints the same)."""


@dataclass(frozen=True)
class Graph:
    """One scenario graph as vehicle ``j`` sees it."""

    index: int
    name: str
    #: ``(i, a_ji)``, ascending ``i``: the order of the neighbour terms of ``e_j``.
    neighbours: Tuple[Tuple[int, float], ...]
    #: ``b_j``; 0 when ``j`` does not hear the leader in this graph.
    leader_weight: float


@dataclass(frozen=True)
class Loss:
    """The loss model of the link ``j <- sender`` (sender 0 is the leader)."""

    sender: int
    delay_ticks: int
    drop: float


@dataclass(frozen=True)
class Contract:
    """Vehicle ``vehicle``'s part of a run (see the module doc)."""

    raw: Dict[str, Any]
    vehicle: int
    vehicles: int
    node_name: str
    mode: str
    run_id: Optional[str]
    #: The scenario's name (what the hello carries).
    scenario_name: str
    #: The run id the contract was made for (``None``: made without one, fits any).
    #: :meth:`with_run_id` changes :attr:`run_id` (the run joined), never this.
    contract_run_id: Optional[str]
    #: ``vehicle.fingerprint.value`` as a number.
    fingerprint: int
    dt: float
    ticks: int
    control_period: float
    agent_rate: float
    plant_rate: float
    #: Realtime: what starts a control step, ``"timer"`` (the agent's own loop at
    #: :attr:`agent_rate`) or ``"sensor"`` (the plant's sample of every
    #: :attr:`trigger_stride`-th tick).
    trigger: str
    #: Realtime, ``"sensor"``: plant ticks per control step (``plant_rate / agent_rate``).
    trigger_stride: int
    realtime_priority: int
    link_timeout_ticks: int
    offset: Tuple[float, float]
    law: Dict[str, Any]
    command_kind: int
    graphs: Tuple[Graph, ...]
    hears: Tuple[int, ...]
    hears_leader: bool
    seed: int
    loss: Tuple[Loss, ...]
    broadcast_wakes: Tuple[str, ...]
    command_wakes: Tuple[str, ...]
    ports: Tuple[Dict[str, Any], ...]
    # Realtime, in a run folder: where the agent writes its loop's timing report.
    timing_report: Optional[str] = None

    @staticmethod
    def from_json(doc: Dict[str, Any]) -> "Contract":
        """From the whole ``cohort schema --json`` document (with its ``vehicle`` part)."""
        from . import wire

        v = doc.get("vehicle") if isinstance(doc, dict) else None
        if v is None:
            raise ContractError(
                "this schema has no vehicle part: make it with "
                "`cohort schema --json --scenario S --vehicle J`"
            )
        if doc.get("schema_version") != wire.SCHEMA_VERSION:
            raise ContractError(
                f"the contract is of schema version {doc.get('schema_version')}, this package "
                f"speaks {wire.SCHEMA_VERSION}: make the contract with the cohort of this checkout"
            )
        try:
            return Contract._from_vehicle(doc, v)
        except (KeyError, TypeError, ValueError) as e:
            raise ContractError(f"the contract lacks or garbles {e}") from None

    @staticmethod
    def _from_vehicle(doc: Dict[str, Any], v: Dict[str, Any]) -> "Contract":
        return Contract(
            raw=doc,
            vehicle=v["vehicle"],
            vehicles=v["vehicles"],
            node_name=v["node_name"],
            mode=v["mode"],
            run_id=v.get("run_id"),
            scenario_name=v["scenario_name"],
            contract_run_id=v.get("run_id"),
            fingerprint=int(v["fingerprint"]["value"], 16),
            dt=v["dt"],
            ticks=v["ticks"],
            control_period=v["control_period"],
            agent_rate=v["agent_rate"],
            plant_rate=v["plant_rate"],
            trigger=str(v["trigger"]),
            trigger_stride=int(v["trigger_stride"]),
            realtime_priority=v["realtime_priority"],
            link_timeout_ticks=v["link_timeout_ticks"],
            offset=(v["offset"][0], v["offset"][1]),
            law=v["law"],
            command_kind=v["command_kind"],
            graphs=tuple(
                Graph(
                    index=g["index"],
                    name=g["name"],
                    neighbours=tuple((int(i), float(w)) for i, w in g["neighbours"]),
                    leader_weight=float(g["leader_weight"]),
                )
                for g in v["graphs"]
            ),
            hears=tuple(v["hears"]),
            hears_leader=v["hears_leader"],
            seed=v["seed"],
            loss=tuple(Loss(l["sender"], l["delay_ticks"], l["drop"]) for l in v["loss"]),
            broadcast_wakes=tuple(v["broadcast_wakes"]),
            command_wakes=tuple(v["command_wakes"]),
            ports=tuple(v["ports"]),
            timing_report=v.get("timing_report"),
        )

    @staticmethod
    def load(path: str, wait: float = 0.0) -> "Contract":
        """From a file (``<run>/external/agent-J.json``). A file not there yet is waited
        for up to ``wait`` seconds: ``cohort run --external`` writes it (whole, by a
        rename) as it starts, so an agent started beside the launcher may look first."""
        deadline = time.monotonic() + wait
        if wait > 0 and not os.path.exists(path):
            print(f"waiting up to {wait:.0f} s for the contract {path}", file=sys.stderr, flush=True)
            while not os.path.exists(path) and time.monotonic() < deadline:
                time.sleep(0.02)
        try:
            with open(path, encoding="utf-8") as f:
                doc = json.load(f)
        except OSError as e:
            raise ContractError(f"cannot read the contract {path}: {e.strerror or e}") from None
        except ValueError as e:
            raise ContractError(f"the contract {path} is not JSON: {e}") from None
        return Contract.from_json(doc)

    @staticmethod
    def from_cohort(
        scenario: str,
        vehicle: int,
        run_id: Optional[str] = None,
        mode: str = "lockstep",
        cohort: Optional[str] = None,
    ) -> "Contract":
        """Asks the ``cohort`` binary (``$COHORT``, else on ``PATH``) for the part of
        vehicle ``vehicle`` of ``scenario``."""
        exe = cohort or os.environ.get("COHORT") or shutil.which("cohort")
        if exe is None:
            raise ContractError(
                "no cohort binary: put it on PATH, set $COHORT, or pass a contract file"
            )
        args: List[str] = [exe, "schema", "--json", "--scenario", scenario]
        args += ["--vehicle", str(vehicle), "--mode", mode]
        if run_id is not None:
            args += ["--run-id", run_id]
        try:
            out = subprocess.run(args, check=True, capture_output=True, text=True)
            doc = json.loads(out.stdout)
        except OSError as e:
            raise ContractError(f"cannot run {exe}: {e.strerror or e}") from None
        except subprocess.CalledProcessError as e:
            said = (e.stderr or "").strip().splitlines()
            raise ContractError(
                f"`cohort schema` failed (exit {e.returncode}): {said[-1] if said else ''}"
            ) from None
        except ValueError as e:
            raise ContractError(f"`cohort schema` printed no JSON: {e}") from None
        return Contract.from_json(doc)

    def law_kind(self) -> str:
        return str(self.law["kind"])

    def service(self, suffix: str, run_id: str) -> str:
        """The full name of one of this run's services (``vehicle/2/sensor``)."""
        return f"cohort/{run_id}/{suffix}"

    def loss_of(self, sender: int) -> Loss:
        for l in self.loss:
            if l.sender == sender:
                return l
        return Loss(sender, 0, 0.0)

    def with_run_id(self, run_id: str) -> "Contract":
        """The same contract for another run id."""
        return dataclasses.replace(self, run_id=run_id)


def differences(
    theirs: Dict[str, Any], ours: Dict[str, Any], covers: Sequence[str] = ()
) -> Optional[str]:
    """What differs between a contract (``theirs``) and the run (``ours``), each a dict
    with ``scenario``, ``vehicle``, ``mode``, ``ticks``, ``run_id`` (``None``: any) and
    ``fingerprint``, in the launcher's words; ``None`` if the fingerprints agree."""
    if theirs["fingerprint"] == ours["fingerprint"]:
        return None
    parts = []
    if theirs["scenario"] != ours["scenario"]:
        parts.append(
            f"the contract is for scenario {theirs['scenario']}, this run is {ours['scenario']}"
        )
    t, o = theirs["run_id"], ours["run_id"]
    if t is not None and o is not None and t != o:
        parts.append(f"the contract is for run {t}, this run is {o}")
    if theirs["ticks"] != ours["ticks"]:
        parts.append(f"the contract is for {theirs['ticks']} ticks, this run has {ours['ticks']}")
    if theirs["mode"] != ours["mode"]:
        parts.append(f"the contract is for {theirs['mode']}, this run is {ours['mode']}")
    if theirs["vehicle"] != ours["vehicle"]:
        parts.append(
            f"the contract is for vehicle {theirs['vehicle']}, this process is agent-{ours['vehicle']}"
        )
    if not parts:
        parts.append(
            "the contract was made from another resolved scenario of the same name (an "
            "edited file, another seed or override): fingerprint "
            f"{theirs['fingerprint']:016x}, this run's {ours['fingerprint']:016x} "
            f"(it covers {', '.join(covers)})"
        )
    return "contract mismatch: " + "; ".join(parts)


def parse_args_contract(argv: Optional[Sequence[str]], description: str):
    """The command line every example shares: where the contract comes from and which
    run to join. Returns the parsed arguments and the contract; raises
    :class:`ContractError` (one line) when there is none to be had."""
    import argparse

    p = argparse.ArgumentParser(description=description)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--contract", help="a contract file (cohort run --external writes one)")
    src.add_argument("--scenario", help="a scenario (path or built-in name); needs --vehicle")
    p.add_argument("--vehicle", type=int, help="(--scenario) the vehicle to replace")
    p.add_argument("--run-id", help="the run to join [default: the contract's]")
    p.add_argument(
        "--mode",
        choices=["lockstep", "realtime"],
        help="(--scenario) the run's mode [default: lockstep]",
    )
    p.add_argument("--cohort", help="(--scenario) the cohort binary [default: $COHORT or PATH]")
    p.add_argument(
        "--contract-wait",
        type=float,
        default=30.0,
        help="(--contract) seconds to wait for the file to appear, as `cohort run "
        "--external` writes it when it starts [default: 30]",
    )
    p.add_argument(
        "--start-timeout",
        type=float,
        default=120.0,
        help="seconds to wait for the launcher's START [default: 120]",
    )
    args = p.parse_args(argv)
    if args.contract:
        contract = Contract.load(args.contract, wait=args.contract_wait)
    else:
        if args.vehicle is None:
            p.error("--scenario needs --vehicle")
        contract = Contract.from_cohort(
            args.scenario, args.vehicle, args.run_id, args.mode or "lockstep", args.cohort
        )
    run_id = args.run_id or contract.run_id
    if run_id is None:
        p.error("no run id: give --run-id (the contract has none)")
    return args, contract.with_run_id(run_id)
