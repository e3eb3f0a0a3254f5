"""The cable points a characterization collects over ROS, against the sim's hidden cable law.

Brings up the simulated stack (as ``jamming characterize --sim`` does), runs the finger part of
the protocol on one finger through :class:`~jamming_control.nodes.characterize_node.RosRigPort`
(``turnbuckles/move_cable`` and ``cable_states`` over the SLCAN link), then compares every
(travel, tension) point the port returned with the tension the sim's own cable law gives at that
travel (``jamming_sim.rig.fingers.FingerBody.build_law`` of the hidden ``sim:`` truth, at the
true chamber vacuum from ``sim/ground_truth``). It prints, per sweep, the mean, spread and
largest error of the reported tension (N), then mu, slack and cable stiffness against the
truth as ratios. ``--dump FILE`` also writes every point and every ``cable_states`` sample.

Run with the quiet lock, one at a time (it brings up a whole stack, about a minute)::

    flock -x /tmp/jamming-quiet.lock python bench/bench_characterize_ros_pairs.py
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from jamming_control.characterize.engine import lines_used, run
from jamming_control.characterize.protocol import default_protocol
from jamming_control.cli import up
from jamming_control.cli.characterize import _clear_object
from jamming_control.cli.ros_client import RosClient
from jamming_control.nodes.characterize_node import RosRigPort
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import load_rig_description

from jamming_interfaces.msg import CableState, SimGroundTruth

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config' / 'rig_sim.yaml'
# The hidden truth of test_characterize_e2e.py's finger.
K_CABLE, SLACK, MU = 4200.0, 0.0012, 0.55


def _config(directory: Path) -> Path:
    data: dict[str, Any] = yaml.safe_load(CONFIG.read_text(encoding='utf-8'))
    data['sim']['fingers'] = {'left': {'cable_stiffness_n_m': K_CABLE, 'cable_slack_m': SLACK,
                                       'friction_coefficient': MU}}
    path = directory / 'rig_hidden.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def _collect(directory: Path, config: Path) -> dict[str, Any]:

    points: list[tuple[float, float, float, float]] = []  # (end time, commanded, travel, T)
    cable: list[tuple[float, float, float]] = []
    truth: list[tuple[float, float]] = []  # (arrival, true vacuum of the finger's line, Pa)

    class LoggingPort(RosRigPort):
        def move_cable(self, finger: str, travel_m: float) -> tuple[float, float]:
            x, t = super().move_cable(finger, travel_m)
            points.append((time.monotonic(), travel_m, x, t))
            return x, t

    args = argparse.Namespace(sim=True, config=str(config), record=False,
                              bag_dir=str(directory / 'bags'), run_dir=str(directory / 'run'),
                              log_dir=str(directory / 'logs'), exit_after=0.0)
    with up.Session(args) as session, RosClient('bench_characterize_ros_pairs') as ros:
        _clear_object(ros, session.description)
        desc = session.description
        line = desc.fingers['left'].line

        def on_cable(msg: Any) -> None:
            if msg.finger == 'left':
                cable.append((time.monotonic(), msg.cable_travel_m, msg.cable_tension_n))

        def on_truth(msg: Any) -> None:
            i = list(msg.line_names).index(line)
            truth.append((time.monotonic(),
                          msg.ambient_pressure_pa - msg.chamber_pressures_pa[i]))

        ros.node.create_subscription(CableState, 'turnbuckles/cable_states', on_cable, 50)
        ros.node.create_subscription(SimGroundTruth, 'sim/ground_truth', on_truth, 10)
        protocol = default_protocol(desc, [], ['left'])
        port = LoggingPort(ros.node, desc)
        port.wait_ready(lines_used(desc, protocol))
        t0 = time.monotonic()
        results = run(port, desc, protocol, lambda step, _f: print(
            f'[{time.monotonic() - t0:6.1f} s] {step}', flush=True))
    f = results.fingers[0]
    return {'mu': f.friction.mu, 'slack': f.cable.slack_m, 'k': f.cable.stiffness_n_m,
            'per_level': list(f.friction.per_level),
            'sweeps': [(s.vacuum_pa, list(s.travel_m), list(s.tension_n))
                       for s in (f.unjammed, *f.jammed)],
            'points': points, 'cable': cable, 'truth': truth,
            'duration_s': results.duration_s}


def _compare(config: Path, data: dict[str, Any]) -> None:
    body = Rig(load_rig_description(str(config))).finger_by_name['left']
    t_truth = np.array([r[0] for r in data['truth']])
    v_truth = np.array([r[1] for r in data['truth']])
    points = data['points']
    print('sweep (measured vacuum) | points | tension - law(travel), N: mean  std  max|.|')
    used = 0
    for vacuum, xs, ts in data['sweeps']:
        # the port's points of this sweep, in order (a move home follows every sweep)
        mine = points[used:used + len(xs)]
        used += len(xs) + 1
        assert all(abs(p[2] - x) < 1e-12 for p, x in zip(mine, xs, strict=True))
        true_vac = 0.0 if vacuum == 0.0 else float(np.median(np.interp(
            [p[0] for p in mine], t_truth, v_truth)))
        law = body.build_law(true_vac, None)
        err = np.array([t - law.tension(body.effective_travel(x))
                        for x, t in zip(xs, ts, strict=True)])
        print(f'{-vacuum / 1e3:5.1f} kPa (true {true_vac / 1e3:5.1f}) | {len(xs):3d} | '
              f'{err.mean():+.4f} {err.std():.4f} {np.abs(err).max():.4f}')
    print(f'mu {data["mu"]:.4f} (ratio {data["mu"] / MU:.3f}), per level '
          + ', '.join(f'{v / 1e3:.0f} kPa {m / MU:.3f}' for v, m in data['per_level'])
          + f'; slack {data["slack"] * 1e3:.4f} mm (ratio {data["slack"] / SLACK:.3f}); '
          f'cable {data["k"]:.0f} N/m (ratio {data["k"] / K_CABLE:.3f}); finger part '
          f'{data["duration_s"]:.1f} s')


def main(argv: list[str] | None = None) -> int:
    """Run once and print the comparison (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--dump', type=Path, help='write the points and samples (JSON) here')
    parser.add_argument('--keep', type=Path, help='work directory to keep (default: a temp)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with tempfile.TemporaryDirectory(prefix='bench-ros-pairs-') as tmp:
        directory = args.keep or Path(tmp)
        directory.mkdir(parents=True, exist_ok=True)
        config = _config(directory)
        data = _collect(directory, config)
        if args.dump:
            args.dump.write_text(json.dumps(data), encoding='utf-8')
        _compare(config, data)
    return 0


if __name__ == '__main__':
    sys.exit(main())
