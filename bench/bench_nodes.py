"""Driver-node command latency against a plain rclpy service round trip, measured in one run.

1. ``regulator_node`` runs in its own process on an Alicat emulator served on a pty by this
   process (``baud=None``: no line pacing, so only the software path is measured). Latency is
   from the ``~/set_pressure`` call (``jamming_interfaces/SetLinePressure``) to the moment the
   setpoint bytes (``AS...``) reach the emulator, stamped in the emulator's receive hook.
2. A trivial ``std_srvs/Trigger`` server runs in another process (this script with
   ``--serve-trigger``); latency is its full call-to-response round trip.

Both are sampled interleaved in the same run, after a warm-up, from one client node. Target:
median(setpoint call -> bytes at the device) <= 2 x median(plain round trip). The bench sets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and leases a ROS_DOMAIN_ID of its own before rclpy
initialises. Run inside the workspace environment (``make bench``, or ``source scripts/env.sh``).

Usage: python bench/bench_nodes.py [--samples 300] [--warmup 30] [--poll-rate 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / 'tests'), str(ROOT / 'src' / 'jamming_control'),
                str(ROOT / 'src' / 'jamming_sim')]

import harness  # noqa: E402
import rclpy  # noqa: E402  (reads ROS_DOMAIN_ID at rclpy.init(), which main() sets first)
from jamming_sim.emulators.alicat import AlicatEmulator  # noqa: E402
from jamming_sim.emulators.pty_server import PtyServer  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from jamming_interfaces.srv import SetLinePressure  # noqa: E402

REGULATOR = 'bench_regulator'
TRIGGER = 'bench_trigger_server'


class StampedDevice:
    """Wraps the emulator; stamps (time.monotonic) every chunk that carries a setpoint command."""

    def __init__(self, inner: AlicatEmulator) -> None:
        self.inner = inner
        self.arrivals: list[float] = []
        self.arrived = threading.Condition()

    def receive(self, data: bytes, now: float) -> bytes:
        stamp = time.monotonic()
        if b'AS' in data.upper():
            with self.arrived:
                self.arrivals.append(stamp)
                self.arrived.notify_all()
        return self.inner.receive(data, now)

    def tick(self, now: float) -> bytes:
        return self.inner.tick(now)

    def reset_link(self) -> None:
        self.inner.reset_link()


def serve_trigger() -> int:
    """The trivial server process: answers ~/trigger until SIGINT."""
    def answer(_request: Any, response: Any) -> Any:
        response.success = True
        return response

    rclpy.init()
    node = Node(TRIGGER)
    node.create_service(Trigger, '~/trigger', answer)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    index = min(len(ordered) - 1, max(0, round(q / 100.0 * (len(ordered) - 1))))
    return ordered[index]


def wait_future(executor: Any, future: Any, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise TimeoutError('service did not answer in time')
        executor.spin_once(timeout_sec=0.01)


def run(samples: int, warmup: int, poll_rate: float) -> int:
    device = StampedDevice(AlicatEmulator('A', unit_label='PSIG', range_low=-14.5,
                                          range_high=0.0))
    logs = Path(tempfile.mkdtemp(prefix='bench_nodes_'))
    processes: list[harness.RosProcess] = []
    server = PtyServer(device, baud=None, name='alicat').start()
    rclpy.init()
    node = Node('bench_nodes_client')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        processes.append(harness.start_executable(
            'jamming_control', 'regulator_node',
            ['--ros-args', '-r', f'__node:={REGULATOR}', '-p', f'port:={server.path}',
             '-p', 'autostart:=true', '-p', 'range_min_pa:=-80000.0', '-p', 'range_max_pa:=0.0',
             '-p', f'poll_rate_hz:={poll_rate}'], logs, name=REGULATOR))
        trigger_argv = [sys.executable, str(Path(__file__).resolve()), '--serve-trigger']
        with open(logs / 'trigger.log', 'wb') as trigger_log:  # the child keeps its own fd
            trigger_process = subprocess.Popen(
                trigger_argv, stdout=trigger_log, stderr=subprocess.STDOUT,
                start_new_session=True, stdin=subprocess.DEVNULL)
        processes.append(harness.RosProcess(name=TRIGGER, argv=trigger_argv,
                                            log_path=logs / 'trigger.log',
                                            process=trigger_process))
        set_client = node.create_client(SetLinePressure, f'/{REGULATOR}/set_pressure')
        trigger_client = node.create_client(Trigger, f'/{TRIGGER}/trigger')
        for client in (set_client, trigger_client):
            if not harness.wait_until(client.service_is_ready, 30.0,
                                      spin=lambda s: executor.spin_once(timeout_sec=s)):
                tails = '\n'.join(p.tail() for p in processes)
                raise harness.HarnessError(f'{client.srv_name} did not appear\n{tails}')

        to_device: list[float] = []
        set_round_trip: list[float] = []
        plain: list[float] = []
        for i in range(warmup + samples):
            # setpoint: call -> bytes at the emulator (and the reply, before the next call)
            seen = len(device.arrivals)
            setpoint = -10000.0 if i % 2 else -20000.0
            start = time.monotonic()
            future = set_client.call_async(SetLinePressure.Request(setpoint_pa=setpoint))
            wait_future(executor, future, 5.0)
            done = time.monotonic()
            response = future.result()
            if not response.accepted:
                raise harness.HarnessError(f'setpoint refused: {response.message}')
            with device.arrived:
                if not device.arrived.wait_for(lambda s=seen: len(device.arrivals) > s, 2.0):
                    raise harness.HarnessError('the setpoint never reached the emulator')
                arrived = device.arrivals[seen]
            # plain rclpy round trip to a trivial server in another process
            t0 = time.monotonic()
            future = trigger_client.call_async(Trigger.Request())
            wait_future(executor, future, 5.0)
            t1 = time.monotonic()
            if i >= warmup:
                to_device.append(arrived - start)
                set_round_trip.append(done - start)
                plain.append(t1 - t0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        for process in reversed(processes):
            process.stop()
        server.stop()

    def ms(values: list[float], q: float) -> float:
        return 1000.0 * percentile(values, q)

    med_dev, p99_dev = ms(to_device, 50), ms(to_device, 99)
    med_rt, p99_rt = ms(set_round_trip, 50), ms(set_round_trip, 99)
    med_plain, p99_plain = ms(plain, 50), ms(plain, 99)
    print(f'nodes: {samples} samples each after {warmup} warm-up, interleaved; regulator polls '
          f'at {poll_rate:g} Hz; ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, '
          f'{os.environ.get("RMW_IMPLEMENTATION", "default rmw")}')
    print(f'nodes: set_pressure call -> setpoint bytes at the emulator: median {med_dev:.3f} ms, '
          f'p99 {p99_dev:.3f} ms (mean {1000 * statistics.fmean(to_device):.3f} ms)')
    print(f'nodes: set_pressure full round trip (incl. device reply): median {med_rt:.3f} ms, '
          f'p99 {p99_rt:.3f} ms')
    print(f'nodes: plain Trigger round trip: median {med_plain:.3f} ms, p99 {p99_plain:.3f} ms')
    ratio_med, ratio_p99 = med_dev / med_plain, p99_dev / p99_plain
    print(f'nodes: ratio (setpoint at device / plain round trip): median {ratio_med:.2f}, '
          f'p99 {ratio_p99:.2f} (target median <= 2.00)')
    ok = ratio_med <= 2.0
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--samples', type=int, default=300, help='measured calls of each kind')
    parser.add_argument('--warmup', type=int, default=30, help='calls discarded first')
    parser.add_argument('--poll-rate', type=float, default=20.0,
                        help='regulator_node poll_rate_hz (its polls share the executor)')
    parser.add_argument('--serve-trigger', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    # Isolation before rclpy loads (also inherited by the two child processes).
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    os.environ.pop('ROS_STATIC_PEERS', None)
    if args.serve_trigger:
        return serve_trigger()  # the parent set the domain already
    lease = harness.lease_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    try:
        return run(args.samples, args.warmup, args.poll_rate)
    finally:
        lease.release()


if __name__ == '__main__':
    raise SystemExit(main())
