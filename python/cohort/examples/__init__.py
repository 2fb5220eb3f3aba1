"""Examples: a foreign agent for Ex. 3.1 (``first_order``) and for the novel law of
Sim. II (``novel``). Run one with ``python -m cohort.examples.novel --help``."""

from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

from ..agent import Agent, Stopped
from ..contract import Contract, parse_args_contract


def main(
    argv: Optional[Sequence[str]],
    description: str,
    kind: str,
    make_law: Callable[[Contract], object],
) -> int:
    """Parses the shared flags, checks the contract's law is ``kind``, runs the agent and
    prints what it did."""
    args, contract = parse_args_contract(argv, description)
    if contract.law_kind() != kind:
        print(
            f"error: vehicle {contract.vehicle} of this run uses the {contract.law_kind()} law, "
            f"this example implements the {kind} law",
            file=sys.stderr,
        )
        return 2
    agent = Agent(contract, make_law(contract), start_timeout=args.start_timeout)
    try:
        stats = agent.run()
    except Stopped as e:
        print(f"agent-{contract.vehicle}: {e}", file=sys.stderr)
        return 1
    print(
        f"agent-{contract.vehicle} done: {stats.ticks} ticks in {stats.wall_s:.3f} s "
        f"({stats.ticks_per_s:.0f} ticks/s), {stats.commands} commands, "
        f"{stats.stale} stale, {stats.misses} missed periods"
        + "".join(f"; {n}" for n in stats.notes),
        file=sys.stderr,
    )
    return 0
