"""The novel distributed law (Thm 4.8-4.10) on a kinematic unicycle in Python, taking
vehicle J's place in a run such as Sim. II (``sim2-novel``), or, with its boundary layer
and the safety filter the contract turns on, ``crossing``.

    cohort run sim2-novel --external agent:2 --run-id demo &
    python -m cohort.examples.novel --contract runs/.../external/agent-2.json
"""

from __future__ import annotations

import sys

from ..laws import NovelLaw
from . import main


def make(c):
    law = c.law
    return NovelLaw(
        float(law["alpha1"]),
        float(law["ku"]),
        float(law["rho1"]),
        float(law["rho2"]),
        c.offset,
        float(law.get("boundary_layer", 0.0)),
    )


if __name__ == "__main__":
    sys.exit(main(None, __doc__.splitlines()[0], "novel", make))
