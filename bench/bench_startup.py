"""Start-up time of the whole simulated stack to "every node active", median over a few runs.

Each run brings up ``jamming up --sim`` exactly as the CLI does (:class:`jamming_control.cli.up.
Session`: sim_rig and its device paths, the two regulator nodes, the valve node and the
turnbuckle node each configured and activated through their lifecycle services, then the mode
manager until it leaves STARTING) and stops it again. Measured per run, from the call into
``Session.__enter__``:

- ``devices``: the sim's device paths exist (sim_rig up, ptys served);
- ``drivers active``: the last lifecycle driver reported ACTIVE;
- ``up``: the mode manager published its first mode other than STARTING (SOFT): the whole
  stack is up and accepting goals; the figure this bench is about;
- ``stop``: the reverse-order SIGINT shutdown of every node.

Printed: every run, then the median and range of each, and each phase's share of the median
start-up. Run inside the workspace environment (``make bench`` or ``source scripts/env.sh``);
the bench leases a ROS_DOMAIN_ID of its own and uses localhost-only discovery.

Usage: python bench/bench_startup.py [--runs 5] [--record]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / 'tests')]

import harness  # noqa: E402
from jamming_control.cli import up  # noqa: E402  (rclpy reads ROS_DOMAIN_ID at init: main() sets it)


def one_run(base: Path, record: bool) -> dict[str, float]:
    marks: dict[str, float] = {}
    plain_wait_paths = up._wait_for_paths
    plain_activate = up._activate

    def wait_paths(*args: Any, **kwargs: Any) -> None:
        plain_wait_paths(*args, **kwargs)
        marks['devices'] = time.monotonic()

    def activate(*args: Any, **kwargs: Any) -> None:
        plain_activate(*args, **kwargs)
        marks['drivers active'] = time.monotonic()

    up._wait_for_paths, up._activate = wait_paths, activate
    args = argparse.Namespace(sim=True, config=str(ROOT / 'config' / 'rig_sim.yaml'),
                              record=record, bag_dir=str(base / 'bags'),
                              run_dir=str(base / 'run'), log_dir=str(base / 'logs'),
                              exit_after=0.0)
    session = up.Session(args)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            t0 = time.monotonic()
            session.__enter__()
            marks['up'] = time.monotonic()
            mode = session.mode
            stop0 = time.monotonic()
            session.__exit__(None, None, None)
            marks['stop'] = time.monotonic() - stop0 + t0
    finally:
        up._wait_for_paths, up._activate = plain_wait_paths, plain_activate
        session.bring.stop()
    if mode != 'SOFT':
        raise SystemExit(f'the stack came up in mode {mode}, not SOFT')
    return {name: stamp - t0 for name, stamp in marks.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--record', action='store_true', help='also start the recorder')
    options = parser.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    lease = harness.lease_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    print(f'stack start-up, {options.runs} runs, ROS_DOMAIN_ID {lease.domain_id}, '
          f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}'
          + (', with the recorder' if options.record else ''))
    phases = ('devices', 'drivers active', 'up', 'stop')
    runs: list[dict[str, float]] = []
    try:
        with tempfile.TemporaryDirectory(prefix='bench_startup_') as tmp:
            for index in range(options.runs):
                runs.append(one_run(Path(tmp) / f'run{index}', options.record))
                print(f'  run {index + 1}: ' + ', '.join(f'{p} {runs[-1][p]:.2f} s'
                                                         for p in phases), flush=True)
    finally:
        lease.release()
    medians = {p: statistics.median(r[p] for r in runs) for p in phases}
    print(f'{"phase":<16} {"median s":>9} {"min s":>7} {"max s":>7}')
    for p in phases:
        values = [r[p] for r in runs]
        print(f'{p:<16} {medians[p]:9.2f} {min(values):7.2f} {max(values):7.2f}')
    up_s = medians['up']
    print(f'share of the median start-up ({up_s:.2f} s): sim and devices '
          f'{medians["devices"] / up_s:.0%}, driver start and activation '
          f'{(medians["drivers active"] - medians["devices"]) / up_s:.0%}, mode manager to SOFT '
          f'{(up_s - medians["drivers active"]) / up_s:.0%}')
    print(f'STARTUP median {up_s:.2f} s to every node active and mode SOFT')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
