"""cohort for Python: take a vehicle's place in a cohort run.

* :mod:`cohort.wire`: the message types as ctypes, from ``schema.json``
  (``cohort schema --json``);
* :class:`Contract`: one vehicle's part of a run;
* :class:`Agent`: the handshake and the tick loop (lockstep or realtime) of cohort's own
  agent, around a law of yours;
* :mod:`cohort.laws`: reference laws that reproduce cohort's bit for bit;
* :mod:`cohort.safety`: the collision-avoidance filter of ``[safety]``, bit for bit too;
* :class:`Observer`: watch a live run (the recorder's frames and events) from outside.
"""

from .agent import Agent, RunStats, Stopped
from .contract import Contract
from .observer import Observer
from . import laws, links, safety, wire

__all__ = ["Agent", "Contract", "Observer", "RunStats", "Stopped", "laws", "links", "safety", "wire"]
