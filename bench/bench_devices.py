"""Device-link benchmarks, ratios measured in one run.

1. Regulator telemetry: poll the Alicat emulator as fast as the driver can over a pty whose
   emulator paces its output to ``--baud`` (a pty itself has no line rate). The line limit is
   ``baud / 10 / (bytes per poll + reply)`` polls/s (8N1); target: achieved >= 80 % of it.
2. CAN: two ODrive axes sending encoder estimates at 100 Hz plus heartbeats at 10 Hz through the
   SLCAN emulator on a pty into python-can's slcan interface and the driver; every frame the
   emulator emitted must arrive (target: 0 lost) over ``--seconds`` (default 60).

Usage: python bench/bench_devices.py [--seconds 60] [--baud 19200] [--poll-seconds 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import can

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / 'src' / 'jamming_control'), str(ROOT / 'src' / 'jamming_sim')]

from jamming_control.devices.alicat_driver import AlicatRegulator  # noqa: E402
from jamming_control.devices.odrive_driver import (  # noqa: E402
    FingerAxisConfig,
    ODriveTurnbuckles,
    TurnbuckleTransmission,
)
from jamming_control.devices.transport import SerialOpener, SerialSettings  # noqa: E402
from jamming_sim.emulators.alicat import AlicatEmulator  # noqa: E402
from jamming_sim.emulators.odrive import GET_ENCODER_ESTIMATES, HEARTBEAT, ODriveEmulator  # noqa: E402
from jamming_sim.emulators.pty_server import PtyServer  # noqa: E402
from jamming_sim.emulators.slcan import SlcanAdapter  # noqa: E402


def bench_regulator(baud: int, seconds: float) -> float:
    emulator = AlicatEmulator(range_low=-14.5, range_high=0.0)
    with PtyServer(emulator, baud=baud, name='alicat') as server:
        driver = AlicatRegulator(SerialOpener(SerialSettings(server.path, baud, 0.2)),
                                 setpoint_range_pa=(-90_000.0, 0.0), command_timeout_s=0.2)
        try:
            driver.open()
            driver.set_setpoint(-50_000.0)
            polls = 0
            reply_bytes = 0
            start = time.monotonic()
            while time.monotonic() - start < seconds:
                reading = driver.poll()
                polls += 1
                reply_bytes += len(reading.raw) + 1
            elapsed = time.monotonic() - start
            counters = driver.counters
        finally:
            driver.close()
    request_bytes = 2  # 'A\r'
    per_poll = request_bytes + reply_bytes / polls
    limit = baud / 10.0 / per_poll
    achieved = polls / elapsed
    ratio = achieved / limit
    print(f'regulator: {polls} polls in {elapsed:.2f} s at {baud} baud, '
          f'{per_poll:.1f} bytes per poll+reply')
    print(f'regulator: achieved {achieved:.1f} polls/s, line limit {limit:.1f} polls/s, '
          f'ratio {ratio:.3f} (target >= 0.80); garbage {counters.garbage_replies}, '
          f'timeouts {counters.timeouts}')
    return ratio


def bench_can(seconds: float) -> int:
    emulator = ODriveEmulator([0, 1])  # 100 Hz encoder estimates, 10 Hz heartbeats each
    tr = TurnbuckleTransmission(lead_m=0.002, gear_ratio=5.0)
    axes = [FingerAxisConfig(f'f{n}', n, tr, (-0.01, 0.01), (0.0, 40.0)) for n in (0, 1)]
    adapter = SlcanAdapter(emulator)
    with PtyServer(adapter, tick_s=0.001, name='slcan') as server:
        bus = can.Bus(interface='slcan', channel=server.path, bitrate=250000, sleep_after_open=0)
        driver = ODriveTurnbuckles(bus, axes, request_torques=False)
        try:
            driver.open()
            start = time.monotonic()
            while time.monotonic() - start < seconds:
                time.sleep(0.1)
                driver.poll()
            emulator.drop_node(0)
            emulator.drop_node(1)  # stop emitting, then let the last frames drain
            time.sleep(0.3)
            counters = driver.counters
            dead = [s.name for s in driver.snapshots().values() if s.heartbeat_age_s is None]
        finally:
            driver.close()
            bus.shutdown()
    # frames the emulated drives put on the bus before python-can opened the channel ('O')
    # never reach the host on real hardware either; count from what the adapter forwarded
    before_open = adapter.frames_dropped_closed
    sent_hb = sum(emulator.sent_count(n, HEARTBEAT) for n in (0, 1))
    sent_enc = sum(emulator.sent_count(n, GET_ENCODER_ESTIMATES) for n in (0, 1))
    forwarded = adapter.frames_to_host
    received = counters.heartbeats + counters.encoder_estimates
    lost = forwarded - received
    print(f'can: {seconds:.0f} s, drives emitted {sent_enc} encoder + {sent_hb} heartbeat frames '
          f'({before_open} before the host opened the channel), adapter forwarded {forwarded}, '
          f'driver received {counters.encoder_estimates} + {counters.heartbeats} '
          f'({received / seconds:.0f} frames/s), lost {lost}, malformed '
          f'{counters.malformed_frames}, heartbeat losses {counters.heartbeat_losses}, '
          f'axes never seen {dead}')
    print(f'can: received/forwarded ratio {received / forwarded:.6f} '
          '(target 1.000000, no frame lost)')
    return lost


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='CAN run length, s')
    parser.add_argument('--baud', type=int, default=19200, help='regulator line rate')
    parser.add_argument('--poll-seconds', type=float, default=5.0, help='regulator run, s')
    args = parser.parse_args()
    ratio = bench_regulator(args.baud, args.poll_seconds)
    lost = bench_can(args.seconds)
    ok = ratio >= 0.8 and lost == 0
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    raise SystemExit(main())
