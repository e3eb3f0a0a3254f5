"""Characterization on randomized simulated rigs: recovered vs true, per parameter, as ratios.

Run: PYTHONPATH=src/jamming_control:src/jamming_sim .venv/bin/python bench/bench_characterize.py
     [--seeds 11 22 33] [--rate 100] [--drive]
(or after ``source scripts/env.sh``: ``python bench/bench_characterize.py``).

Each seed draws a rig whose ``sim:`` truth differs from nominal
(:func:`jamming_control.characterize.sim_port.randomized_description`), runs the whole protocol
on the pure simulated rig (virtual time, the valve board's 10-bit chamber sensor at its poll
rate) and only then reads the truth. Printed per parameter: recovered / true (1.000 = exact),
with the targets of issue 18: time constants within 5 %, leaks within 10 %, mu within 10 %.
Also the protocol's duration in sim time (the real-time length of ``jamming characterize``
without the ROS round trips) and the wall time of the run here. With ``--drive`` the finger
sweeps go through the sim's emulated ODrive axes as over ROS, each point read once the drive
settled (``SimRigPort(drive=True)``); without it the cable travel is set directly.

Then the calibrated stack (``--stack``, on by default; ``--only-stack`` skips the seeds): two rigs
whose finger lines are faster (0.24 s) and slower (1.5 s) than nominal (0.67 s) are
characterized, and the mode manager's behaviours and hold monitor run on the pure sim
(:class:`jamming_control.characterize.sim_loop.SimLoop`) with nominal values and with the
calibration: jam and pinch outcome and time (calibrated / nominal), a leak opened mid-hold (when
it is flagged, its estimated rate / the true ``G |p| / V``), and a leak on a line held on closed
valves (when it faults, rate ratio).
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

import yaml
from jamming_control.characterize.calibration import calibration_from_results, parse_calibration
from jamming_control.characterize.engine import run
from jamming_control.characterize.leak import FAULT, WARN
from jamming_control.characterize.protocol import default_protocol
from jamming_control.characterize.sim_loop import SimLoop
from jamming_control.characterize.sim_port import (
    SimRigPort,
    finger_lines_description,
    randomized_description,
    sim_truth,
)
from jamming_control.modes.behaviours import FaultMonitor, JamBehaviour, PinchBehaviour
from jamming_control.modes.calibrated_timing import with_calibration
from jamming_control.modes.observation import SetValve, ValveState
from jamming_sim.rig.faults import FaultInjector
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import RigDescription

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {'fill_tau_s': 0.05, 'exhaust_tau_s': 0.05, 'leak_tau_s': 0.10, 'mu': 0.10,
           'cable_stiffness_n_m': 0.05}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[11, 22, 33])
    parser.add_argument('--rate', type=float, default=100.0, help='sim physics rate, Hz')
    parser.add_argument('--no-stack', dest='stack', action='store_false',
                        help='skip the calibrated-stack comparison')
    parser.add_argument('--only-stack', action='store_true',
                        help='only the calibrated-stack comparison')
    parser.add_argument('--drive', action='store_true',
                        help='sweep the fingers through the emulated ODrive axes')
    args = parser.parse_args()
    ok = True
    if not args.only_stack:
        ok = characterization(args)
    if args.stack:
        ok &= calibrated_stack()
    return 0 if ok else 1


def characterization(args: argparse.Namespace) -> bool:
    """Recovered vs true per parameter on the randomized rigs; True when every target is met."""
    worst: dict[str, float] = {}
    print(f'{"seed":>4} {"name":<13} {"parameter":<20} {"true":>11} {"recovered":>11} '
          f'{"ratio":>7}')
    for seed in args.seeds:
        desc = randomized_description(ROOT / 'config' / 'rig_sim.yaml', seed)
        t0 = time.perf_counter()
        port = SimRigPort(Rig(desc, rate_hz=args.rate), drive=args.drive)
        results = run(port, desc, default_protocol(desc))
        wall = time.perf_counter() - t0
        truth = sim_truth(desc)  # read only after the fit
        rows = []
        for line in results.lines:
            t = truth[line.name]
            rows += [(line.name, 'fill_tau_s', t['fill_tau_s'], line.mean_tau('fill')[0]),
                     (line.name, 'exhaust_tau_s', t['exhaust_tau_s'],
                      line.mean_tau('exhaust')[0]),
                     (line.name, 'leak_tau_s', t['leak_tau_s'], line.leak.fit.tau_leak_s)]
        for f in results.fingers:
            t = truth[f.name]
            rows += [(f.name, 'cable_stiffness_n_m', t['cable_stiffness_n_m'],
                      f.cable.stiffness_n_m), (f.name, 'mu', t['mu'], f.friction.mu)]
            slack_true, slack_got = t['cable_slack_m'] * 1e3, f.cable.slack_m * 1e3
            print(f'{seed:>4} {f.name:<13} {"cable_slack_mm":<20} {slack_true:>11.4g} '
                  f'{slack_got:>11.4g} {"(abs)":>7}')
        for name, param, true, got in rows:
            ratio = got / true
            worst[param] = max(worst.get(param, 0.0), abs(ratio - 1.0))
            print(f'{seed:>4} {name:<13} {param:<20} {true:>11.4g} {got:>11.4g} {ratio:>7.3f}')
        print(f'{seed:>4} protocol {results.duration_s:.1f} s of sim time, {wall:.1f} s wall here')
    print('\nworst |ratio - 1| over the seeds (target):')
    ok = True
    for param, err in worst.items():
        passed = err <= TARGETS[param]
        ok &= passed
        print(f'  {param:<20} {err:6.3f}  ({TARGETS[param]:.2f})  {"ok" if passed else "MISSED"}')
    return ok


def _characterized(desc: RigDescription) -> RigDescription:
    lines = [spec.line for spec in desc.fingers.values()]
    results = run(SimRigPort(Rig(desc, rate_hz=100.0)), desc,
                  default_protocol(desc, lines=lines, fingers=list(desc.fingers)))
    data = yaml.safe_load(yaml.safe_dump(calibration_from_results(results)))
    return with_calibration(desc, parse_calibration(data, desc, '<bench>'))


def _run(desc: RigDescription, stack: RigDescription, behaviour: object) -> tuple[bool, float]:
    loop = SimLoop(Rig(desc, rate_hz=250.0))
    outcome, fault, seconds = loop.run(behaviour, FaultMonitor(stack))  # type: ignore[arg-type]
    return fault is None and outcome is not None and outcome.success, seconds


def _true_rate(loop: SimLoop, line: str) -> float:
    chamber = loop.rig.pneumatics.lines[line]
    g = chamber.leak_conductance_m3_s + chamber.extra_leak_m3_s
    return abs(chamber.pressure_pa) * g / chamber.volume_m3


def calibrated_stack() -> bool:
    """Nominal vs calibrated behaviours and leak detection; True when the issue's claims hold."""
    base = ROOT / 'config' / 'rig_sim.yaml'
    rigs = {'fast': finger_lines_description(base, 0.6, 5.0e-5),
            'slow': finger_lines_description(base, 1.5, 2.0e-5)}
    ok = True
    print('\ncalibrated stack on the pure sim (finger lines: fast 0.24 s, slow 1.5 s, nominal '
          '0.67 s)')
    print(f'{"rig":<5} {"behaviour":<6} {"nominal":>16} {"calibrated":>16} {"ratio":>7}')
    for label, desc in rigs.items():
        calibrated = _characterized(desc)
        for name, make in (('jam', JamBehaviour), ('pinch', PinchBehaviour)):
            got = {}
            for which, stack in (('nominal', desc), ('calibrated', calibrated)):
                got[which] = _run(desc, stack, make(stack))
            (_, n_s), (c_ok, c_s) = got['nominal'], got['calibrated']
            shown = [f'{"ok" if good else "FAILED"} {s:6.2f} s' for good, s in (got['nominal'],
                                                                                got['calibrated'])]
            print(f'{label:<5} {name:<6} {shown[0]:>16} {shown[1]:>16} {c_s / n_s:7.3f}')
            ok &= c_ok and (label != 'fast' or name != 'pinch' or c_s < n_s)
        if label != 'fast':
            continue
        monitor = FaultMonitor(calibrated)
        loop = SimLoop(Rig(desc, rate_hz=250.0))
        outcome, _, _ = loop.run(JamBehaviour(calibrated), monitor)
        holds = dict(outcome.holds) if outcome is not None else {}
        loop.hold(monitor, holds, 10.0)
        volume = loop.rig.pneumatics.lines['finger_left'].volume_m3
        FaultInjector(loop.rig).apply('finger_left', 'leak', volume / 20.0)
        _, flagged = loop.hold(monitor, holds, 10.0, until=WARN)
        loop.hold(monitor, holds, 3.0)
        ratio = monitor.leaks['finger_left'].rate_pa_s / _true_rate(loop, 'finger_left')
        print(f'leak tau 20 s opened mid-hold (inlet open): flagged after {flagged:.2f} s, '
              f'rate estimated / true {ratio:.3f} (target: within 3 s, 0.8..1.2)')
        ok &= flagged <= 3.0 and 0.8 <= ratio <= 1.2
        monitor = FaultMonitor(calibrated)
        loop = SimLoop(Rig(desc, rate_hz=250.0))
        outcome, _, _ = loop.run(JamBehaviour(calibrated), monitor)
        loop.execute([SetValve('finger_left', ValveState.HOLD)])
        loop.hold(monitor, holds, 4.0)
        FaultInjector(loop.rig).apply('finger_left', 'leak', volume / 100.0)
        _, flagged = loop.hold(monitor, holds, 20.0, until=FAULT)
        fault, after = loop.hold(monitor, holds, 20.0)
        found = re.search(r'leak of (\S+) Pa/s', fault.reason if fault else '')
        ratio = float(found.group(1)) / _true_rate(loop, 'finger_left') if found else 0.0
        print(f'leak tau 100 s on a line held on closed valves: fault after '
              f'{flagged + after:.2f} s, rate in the message / true {ratio:.3f} (target: within '
              '6 s, 0.8..1.2)')
        ok &= fault is not None and flagged + after <= 6.0 and 0.8 <= ratio <= 1.2
    return ok


if __name__ == '__main__':
    raise SystemExit(main())
