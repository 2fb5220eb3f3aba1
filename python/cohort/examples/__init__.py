"""Examples: a foreign agent for Ex. 3.1 (``first_order``), for the novel law of Sim. II
(``novel``, also ``crossing``'s, through the safety filter) and for the look-ahead law
(``look_ahead``, ``sim2-car``'s cars, also ``crossing-car``'s, through the filter). Run
one with ``python -m cohort.examples.novel --help``.

Every failure ends with one line on stderr and a non-zero status, never a traceback:
2 for a contract that cannot be had or does not fit the run (the launcher's refusal,
which it also prints), 1 for a run stopped before its end or a START that never came."""

from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

from ..agent import Agent, Stopped
from ..contract import Contract, ContractError, ContractMismatch, parse_args_contract


def main(
    argv: Optional[Sequence[str]],
    description: str,
    kind: str,
    make_law: Callable[[Contract], object],
) -> int:
    """Parses the shared flags, checks the contract's law is ``kind``, runs the agent and
    prints what it did."""
    try:
        args, contract = parse_args_contract(argv, description)
    except ContractError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if contract.law_kind() != kind:
        print(
            f"error: vehicle {contract.vehicle} of this run uses the {contract.law_kind()} law, "
            f"this example implements the {kind} law",
            file=sys.stderr,
        )
        return 2
    try:
        agent = Agent(contract, make_law(contract), start_timeout=args.start_timeout)
    except (ContractError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        stats = agent.run()
    except ContractMismatch as e:
        print(f"agent-{contract.vehicle}: the launcher refused this contract: {e}", file=sys.stderr)
        return 2
    except (Stopped, TimeoutError) as e:
        print(f"agent-{contract.vehicle}: {e}", file=sys.stderr)
        return 1
    except iox2_errors() as e:
        print(f"agent-{contract.vehicle}: iceoryx2 refused a port: {e!r}", file=sys.stderr)
        return 1
    except Exception as e:  # noqa: BLE001 - an example ends in one line, whatever failed
        print(f"agent-{contract.vehicle}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(
        f"agent-{contract.vehicle} done: {stats.ticks} ticks in {stats.wall_s:.3f} s "
        f"({stats.ticks_per_s:.0f} ticks/s), {stats.commands} commands, "
        f"{stats.stale} stale, {stats.misses} missed periods"
        + "".join(f"; {n}" for n in stats.notes),
        file=sys.stderr,
    )
    return 0


def iox2_errors() -> tuple:
    """The exception types iceoryx2's bindings raise when a port cannot be had (a
    service of the run with other settings, say): said in one line, like the others."""
    import iceoryx2

    return tuple(
        t
        for t in vars(iceoryx2).values()
        if isinstance(t, type) and issubclass(t, Exception) and t.__module__.startswith("iceoryx2")
    ) or (RuntimeError,)
