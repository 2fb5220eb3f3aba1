"""The look-ahead-point law (docs/control-laws.md §14) in Python, taking vehicle J's place
in a run of unicycles or cars, such as Sim. II on car-like vehicles (``sim2-car``), or the
cars' crossing (``crossing-car``) through the safety filter the contract turns on.

    cohort run sim2-car --external agent:3 --run-id demo &
    python -m cohort.examples.look_ahead --contract runs/.../external/agent-3.json
"""

from __future__ import annotations

import sys

from ..laws import LookAheadLaw
from . import main


def make(c):
    law = c.law
    return LookAheadLaw(
        float(law["distance"]),
        float(law["gain"]),
        float(c.raw["vehicle"]["turn_radius"]),
        c.offset,
    )


if __name__ == "__main__":
    sys.exit(main(None, __doc__.splitlines()[0], "look-ahead", make))
