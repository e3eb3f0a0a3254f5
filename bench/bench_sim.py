"""Simulated-rig speed: free-running real-time factor and CPU use in real time, at 200 Hz.

Targets (issue 5): >= 20x real time free-running; < 25 % of one core in real time at 200 Hz.
Both are measured in this one run and printed as ratios. The free-running figure includes the
device bridge (emulators on ptys, hooks, sync) and one ground-truth snapshot per 10 steps
(20 Hz of sim time); the CPU figure is time.process_time() of the whole process (physics thread
plus the four emulator server threads) over wall time.
"""

from __future__ import annotations

import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'jamming_sim'))

from jamming_sim.rig import DeviceBridge, FaultInjector, Rig  # noqa: E402
from jamming_sim.rig_description import load_rig_description  # noqa: E402

RATE_HZ = 200.0
SNAPSHOT_EVERY = 10


def scripted(rig: Rig, i: int) -> None:
    # A grasp-like workload: pump down, open the finger lines, pull the cables.
    if i == 0:
        rig.command_regulator('vacuum_regulator', -85_000.0)
        rig.command_regulator('pressure_regulator', 16_000.0)
        for line in ('finger_left', 'finger_right', 'actuator', 'lock'):
            rig.command_line(line, True, False)


def free_run(seconds_sim: float) -> float:
    rig = Rig(load_rig_description(ROOT / 'config' / 'rig_sim.yaml'), rate_hz=RATE_HZ)
    with tempfile.TemporaryDirectory() as tmp, DeviceBridge(rig, tmp) as devices:
        faults = FaultInjector(rig, devices)
        steps = int(seconds_sim * RATE_HZ)
        start = time.perf_counter()
        for i in range(steps):
            scripted(rig, i)
            with rig.lock:
                devices.sync()
                for f in rig.fingers:  # cable travel ramps as if the motors were pulling
                    rig.set_cable_travel(f.name, min(0.006, 1e-5 * i))
                rig.step()
                faults.tick(rig.time_s)
                if i % SNAPSHOT_EVERY == 0:
                    rig.snapshot()
        wall = time.perf_counter() - start
    return seconds_sim / wall


def real_time_cpu(seconds_wall: float) -> tuple[float, float]:
    rig = Rig(load_rig_description(ROOT / 'config' / 'rig_sim.yaml'), rate_hz=RATE_HZ)
    with tempfile.TemporaryDirectory() as tmp, DeviceBridge(rig, tmp) as devices:
        faults = FaultInjector(rig, devices)
        stop = threading.Event()

        def loop() -> None:
            t0 = time.monotonic()
            i = 0
            while not stop.is_set():
                scripted(rig, i)
                with rig.lock:
                    devices.sync()
                    rig.step()
                    faults.tick(rig.time_s)
                    if i % SNAPSHOT_EVERY == 0:
                        rig.snapshot()
                i += 1
                stop.wait(max(0.0, t0 + rig.time_s - time.monotonic()))

        thread = threading.Thread(target=loop)
        cpu0, wall0 = time.process_time(), time.monotonic()
        thread.start()
        time.sleep(seconds_wall)
        stop.set()
        thread.join()
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
        return cpu / wall, rig.time_s / wall


def main() -> int:
    rtf = free_run(30.0)
    cpu, rt_rtf = real_time_cpu(5.0)
    print(f'free-running real-time factor at {RATE_HZ:g} Hz: {rtf:.1f}x '
          f'(target >= 20x: ratio {rtf / 20.0:.2f})')
    print(f'real-time mode at {RATE_HZ:g} Hz: CPU {100 * cpu:.1f} % of one core '
          f'(target < 25 %: ratio {cpu / 0.25:.2f}), achieved real-time factor {rt_rtf:.3f}')
    return 0 if rtf >= 20.0 and cpu < 0.25 else 1


if __name__ == '__main__':
    sys.exit(main())
