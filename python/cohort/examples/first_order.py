"""Example 3.1 of the thesis in Python: a first-order agent ``ds/dt = u`` with the
sliding-mode law ``u = -e_j(s) - p sign(e_j(s))`` (3.8), taking vehicle J's place.

    cohort run ex3.1-first-order --external agent:5 --run-id demo &
    python -m cohort.examples.first_order --contract runs/.../external/agent-5.json
"""

from __future__ import annotations

import sys

from ..laws import FirstOrderLaw
from . import main

if __name__ == "__main__":
    sys.exit(
        main(
            None,
            __doc__.splitlines()[0],
            "first-order",
            lambda c: FirstOrderLaw(float(c.law["p"])),
        )
    )
