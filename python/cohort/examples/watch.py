"""Watch a live run from outside: ``python -m cohort.examples.watch RUN_ID`` prints a line
per second (tick, time, the largest position error, live vehicles, connectivity) and each
event as it is written, until the run's last tick (exit 0); exit 2 when there is no such
run or no observer slot is left."""

from __future__ import annotations

import sys
import time
from typing import List, Optional

from cohort.observer import NoRun, Observer


def main(argv: Optional[List[str]] = None) -> int:
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m cohort.examples.watch",
        description="Print a line per period of a live cohort run (tick, time, largest "
        "position error, live vehicles, connectivity) and its events as they come.",
    )
    p.add_argument("run_id", help="the run id (`cohort run ... --run-id ID`)")
    p.add_argument("--period", type=float, default=1.0, help="seconds between lines (default 1)")
    p.add_argument("--wait", type=float, default=30.0, help="seconds to wait for the run (default 30)")
    a = p.parse_args(argv)
    obs = Observer(a.run_id)
    try:
        obs.open(timeout=a.wait)
    except (NoRun, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{'tick':>8} {'t [s]':>9} {'max e_pos [m]':>14} {'alive':>6} {'connected':>9}")
    try:
        while True:
            time.sleep(a.period)
            obs.frames()
            for tick, kind, detail in obs.events():
                print(f"{tick:>8} event {kind}: {detail}")
            f = obs.last_frame
            if f is not None:
                m = f.vehicles
                alive = [j for j in range(m) if f.alive >> j & 1]
                worst = max((f.errors[j][0] for j in alive), default=0.0)
                print(
                    f"{f.header.tick:>8} {f.header.sim_time:>9.3f} {worst:>14.6f} "
                    f"{len(alive):>6} {'yes' if f.connected else 'no':>9}",
                    flush=True,
                )
            if obs.ended():
                return 0
    except KeyboardInterrupt:
        return 130
    finally:
        obs.close()


if __name__ == "__main__":
    sys.exit(main())
