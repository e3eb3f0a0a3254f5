"""CPU of every node of the simulated stack, idle and over the demo, against an rclpy floor.

Measured in one run on this machine (``make bench``, or ``python bench/bench_idle.py`` inside
``source scripts/env.sh``):

1. **Idle.** ``jamming up --sim`` brings the stack up; once it is SOFT the bench reads each
   node's publications and subscriptions from the ROS graph, measures every published topic's
   rate and keeps one serialized sample of each. For every node it then starts a **floor**: a
   plain rclpy process (SingleThreadedExecutor, no work in any callback) with the same
   subscriptions (on the node's own topics, so it receives the same traffic) and the same
   publications (same types, same rates, the node's own serialized samples, on topics under
   ``/bench_floor/<node>/`` so nothing in the stack sees them). Stack and floors then run side by
   side for ``--seconds`` (default 60) and each process's CPU time is read from
   ``/proc/<pid>/stat`` at both ends of the window. Over the same window the bench checks the
   heartbeat's and ``grasper_state``'s rates (mean within 1 %, no gap over two periods).
2. **Loaded.** The same stack with a busy loop from this bench on the other core for
   ``--seconds``: heartbeat gaps, each driver's state-topic rate against its ``poll_rate_hz``,
   and the drivers' poll-timeout counters (``timeouts`` in their ``/diagnostics``).
3. **Demo.** ``jamming demo`` (its own bring-up) while the bench samples each node's CPU; the
   stack's mean CPU over the demo's run and the demo's step times.

Targets (issue 15): whole idle stack without the sim <= 0.30 of one core; mode manager <= 10 %;
each driver <= 1.5x its floor; the sim <= 10 %; the stack's mean over the demo <= 0.5 core;
heartbeat and ``grasper_state`` at their nominal rates. The bench prints every figure and a
verdict per target and exits 0 whatever the verdicts (it measures; it does not gate).

Usage: python bench/bench_idle.py [--seconds 60] [--skip-load] [--skip-demo] [--json FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / 'tests')]

import harness  # noqa: E402
import rclpy  # noqa: E402  (reads ROS_DOMAIN_ID at rclpy.init(), which main() sets first)
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: E402

FLOOR_PREFIX = '/bench_floor'
DRIVERS = ('vacuum_regulator', 'pressure_regulator', 'valves', 'turnbuckles')
SUPERVISOR = ('mode_manager',)
SIM = 'sim_rig'
IGNORED_TOPICS = {'/rosout', '/parameter_events'}
CLK_TCK = os.sysconf('SC_CLK_TCK')


# ----------------------------------------------------------------------------------- processes

def cpu_seconds(pid: int) -> float:
    """User + system CPU time of every thread of ``pid`` so far, s (0.0 once it has ended)."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return 0.0
    fields = text.rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f'/proc/{pid}/task').glob('*'):
        try:
            out += [int(c) for c in (task / 'children').read_text().split()]
        except OSError:
            continue
    return out


def node_pids(root: int) -> dict[str, int]:
    """Every process below ``root`` started with ``-r __node:=NAME``, by node name."""
    found: dict[str, int] = {}
    stack = [root]
    while stack:
        pid = stack.pop()
        stack += _children(pid)
        try:
            argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        for arg in argv:
            if arg.startswith(b'__node:='):
                found[arg.split(b'=', 1)[1].decode()] = pid
    return found


def _descendants(root: int) -> list[int]:
    out: list[int] = []
    stack = [root]
    while stack:
        for child in _children(stack.pop()):
            out.append(child)
            stack.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def stop(process: subprocess.Popen[Any], grace_s: float = 20.0) -> None:
    """SIGINT the process group (drivers go safe), then SIGKILL what is left after ``grace_s``.

    What is left includes the processes below it in sessions of their own (``jamming up``
    starts every node in its own): they are SIGTERMed, then SIGKILLed, by pid, so no node
    outlives the bench.
    """
    below = _descendants(process.pid)
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(grace_s)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    left = [pid for pid in below if _alive(pid)]
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(_alive(pid) for pid in left):
            time.sleep(0.1)
        left = [pid for pid in left if _alive(pid)]
        if not left:
            return


def busy_loop() -> subprocess.Popen[Any]:
    """A process that keeps one core busy until it is stopped."""
    code = 'import signal\nsignal.signal(signal.SIGINT, signal.SIG_DFL)\nwhile True: pass'
    return subprocess.Popen([sys.executable, '-c', code], start_new_session=True)


# ------------------------------------------------------------------------------------ observer

def message_type(name: str) -> Any:
    """The Python class of ``pkg/msg/Type``."""
    package, kind, type_name = name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), type_name)


@dataclass
class TopicTrace:
    """Arrival times (monotonic, s) and one serialized sample of one topic."""

    type_name: str
    arrivals: list[float] = field(default_factory=list)
    sample: bytes = b''

    def window(self, start: float, end: float) -> list[float]:
        return [t for t in self.arrivals if start <= t <= end]


class Observer:
    """One rclpy node in this process that subscribes (raw) to topics and timestamps arrivals."""

    def __init__(self) -> None:
        rclpy.init()
        self.node = rclpy.create_node('bench_idle_observer')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.traces: dict[str, TopicTrace] = {}
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._spin, name='observer', daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running:
            self.executor.spin_once(timeout_sec=0.1)

    def watch(self, topic: str, type_name: str) -> None:
        """Subscribe to ``topic`` (idempotent); QoS: depth 50, reliable, volatile."""
        if topic in self.traces:
            return
        trace = TopicTrace(type_name)
        self.traces[topic] = trace

        def arrived(data: bytes) -> None:
            with self.lock:
                trace.arrivals.append(time.monotonic())
                if not trace.sample:
                    trace.sample = data
        self.node.create_subscription(message_type(type_name), topic, arrived, 50, raw=True)

    def watch_diagnostics(self) -> None:
        def arrived(message: Any) -> None:
            with self.lock:
                for status in message.status:
                    self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', arrived, 50)

    def graph(self, node: str) -> tuple[list[tuple[str, str]], list[tuple[str, str]]]:
        """(publications, subscriptions) of ``node`` as (topic, type) pairs, ROS's own ones out.

        A node's ``<node>_taker`` (a second node in the same process whose subscriptions no
        executor spins: the mode manager's data topics) counts as the node's own.
        """
        deadline = time.monotonic() + 10.0  # 'up' can come before discovery shows the node
        while node not in self.node.get_node_names() and time.monotonic() < deadline:
            time.sleep(0.1)
        pubs = self.node.get_publisher_names_and_types_by_node(node, '/')
        subs = self.node.get_subscriber_names_and_types_by_node(node, '/')
        if f'{node}_taker' in self.node.get_node_names():
            subs += self.node.get_subscriber_names_and_types_by_node(f'{node}_taker', '/')

        def keep(pairs: list[tuple[str, list[str]]]) -> list[tuple[str, str]]:
            return [(topic, types[0]) for topic, types in pairs
                    if topic not in IGNORED_TOPICS and not topic.startswith(FLOOR_PREFIX)
                    and '/_action/' not in topic and not topic.endswith('/_service_event')]
        return keep(pubs), keep(subs)

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.shutdown()


# --------------------------------------------------------------------------------------- floor

def floor_main(spec_path: str) -> int:
    """The floor process: the spec's publications and subscriptions, no work, single thread."""
    spec = json.loads(Path(spec_path).read_text())
    rclpy.init()
    node = rclpy.create_node(spec['name'])
    keep: list[Any] = []
    for topic, type_name in spec['subscriptions']:
        keep.append(node.create_subscription(message_type(type_name), topic,
                                             lambda _msg: None, 10, raw=True))
    for topic, type_name, rate_hz, sample_hex in spec['publications']:
        publisher = node.create_publisher(message_type(type_name), topic, 10)
        sample = bytes.fromhex(sample_hex)
        keep.append(node.create_timer(1.0 / rate_hz,
                                      lambda p=publisher, s=sample: p.publish(s)))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def floor_topic(node: str, topic: str) -> str:
    return f'{FLOOR_PREFIX}/{node}/' + topic.strip('/').replace('/', '_')


# ------------------------------------------------------------------------------------- figures

def rate_figures(arrivals: list[float], start: float, end: float) -> tuple[float, float]:
    """(mean rate Hz, worst gap s) of the arrivals inside [start, end]."""
    inside = [t for t in arrivals if start <= t <= end]
    if len(inside) < 2:
        return 0.0, end - start
    gaps = [b - a for a, b in itertools.pairwise(inside)]
    edges = [inside[0] - start, end - inside[-1]]
    return (len(inside) - 1) / (inside[-1] - inside[0]), max(gaps + edges)


def verdict(ok: bool) -> str:
    return 'met' if ok else 'NOT MET'


def wait_for_line(process: subprocess.Popen[str], pattern: str, timeout_s: float,
                  lines: list[str]) -> None:
    """Read the process's stdout until a line matches ``pattern`` (lines kept in ``lines``)."""
    deadline = time.monotonic() + timeout_s
    assert process.stdout is not None
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            raise RuntimeError('the bring-up ended early:\n' + ''.join(lines[-20:]))
        lines.append(line)
        if re.search(pattern, line):
            return
    raise RuntimeError(f'no line matching {pattern!r} within {timeout_s} s')


def drain(process: subprocess.Popen[str], lines: list[str]) -> threading.Thread:
    def run() -> None:
        assert process.stdout is not None
        for line in process.stdout:
            lines.append(line)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


# -------------------------------------------------------------------------------------- phases

def idle_and_loaded(args: argparse.Namespace, work: Path, report: dict[str, Any]) -> None:
    env = dict(os.environ)
    lines: list[str] = []
    up = subprocess.Popen(
        ['jamming', 'up', '--sim', '--config', str(ROOT / 'config' / 'rig_sim.yaml'),
         '--run-dir', str(work / 'run'), '--log-dir', str(work / 'logs')],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        start_new_session=True)
    floors: list[subprocess.Popen[Any]] = []
    load: subprocess.Popen[Any] | None = None
    observer: Observer | None = None
    try:
        wait_for_line(up, r'^up in ', 90.0, lines)
        drain(up, lines)
        print(''.join(lines).rstrip())
        pids = node_pids(up.pid)
        observer = Observer()
        observer.watch_diagnostics()
        time.sleep(3.0)  # discovery of the observer
        graphs = {name: observer.graph(name) for name in pids}
        for pubs, _subs in graphs.values():
            for topic, type_name in pubs:
                observer.watch(topic, type_name)
        print(f'measuring topic rates for {args.rate_seconds:.0f} s ...', flush=True)
        rate_start = time.monotonic()
        time.sleep(args.rate_seconds)
        rate_end = time.monotonic()
        rates: dict[str, float] = {}
        with observer.lock:
            for topic, trace in observer.traces.items():
                rates[topic] = len(trace.window(rate_start, rate_end)) / (rate_end - rate_start)

        for name, (pubs, subs) in graphs.items():
            publications = []
            for topic, type_name in pubs:
                trace = observer.traces[topic]
                if rates.get(topic, 0.0) > 0.05 and trace.sample:
                    publications.append((floor_topic(name, topic), type_name, rates[topic],
                                         trace.sample.hex()))
            spec = {'name': f'floor_{name}', 'subscriptions': subs,
                    'publications': publications}
            spec_path = work / f'floor_{name}.json'
            spec_path.write_text(json.dumps(spec))
            floors.append(subprocess.Popen([sys.executable, __file__, '--floor', str(spec_path)],
                                           start_new_session=True))
            for topic, type_name, _rate, _hex in publications:
                observer.watch(topic, type_name)
        floor_pids = {f'floor_{name}': p.pid for name, p in zip(graphs, floors, strict=True)}
        time.sleep(4.0)  # floors discover and settle

        def window(label: str) -> dict[str, Any]:
            everyone = {**pids, **floor_pids}
            print(f'{label}: measuring CPU for {args.seconds:.0f} s ...', flush=True)
            with observer.lock:
                timeouts0 = {k: v.get('timeouts') for k, v in observer.diagnostics.items()}
            before = {n: cpu_seconds(p) for n, p in everyone.items()}
            start = time.monotonic()
            time.sleep(args.seconds)
            end = time.monotonic()
            after = {n: cpu_seconds(p) for n, p in everyone.items()}
            with observer.lock:
                timeouts1 = {k: v.get('timeouts') for k, v in observer.diagnostics.items()}
                traces = {t: list(tr.arrivals) for t, tr in observer.traces.items()}
            cpu = {n: (after[n] - before[n]) / (end - start) for n in everyone}
            topics = {}
            for topic, arrivals in traces.items():
                mean, gap = rate_figures(arrivals, start, end)
                topics[topic] = {'mean_hz': mean, 'worst_gap_s': gap}
            timeouts = {}
            for name in timeouts1:
                a, b = timeouts0.get(name), timeouts1.get(name)
                if a is not None and b is not None and a.isdigit() and b.isdigit():
                    timeouts[name] = int(b) - int(a)
            return {'cpu': cpu, 'topics': topics, 'poll_timeouts': timeouts}

        report['idle'] = window('idle')
        report['rates_at_start'] = rates
        if not args.skip_load:
            load = busy_loop()
            time.sleep(1.0)
            report['loaded'] = window('loaded (one core busy)')
    finally:
        if load is not None:
            stop(load, 2.0)
        for floor in floors:
            stop(floor, 5.0)
        if observer is not None:
            observer.close()
        stop(up)


def demo_phase(work: Path, report: dict[str, Any]) -> None:
    print("demo: running jamming demo while sampling each node's CPU ...", flush=True)
    out = work / 'demo'
    demo = subprocess.Popen(['jamming', 'demo', '--out', str(out), '--run-dir',
                             str(work / 'demo-run')],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    lines: list[str] = []
    reader = drain(demo, lines)
    first: dict[str, tuple[float, float]] = {}
    last: dict[str, tuple[float, float]] = {}
    up_seen = None
    try:
        while demo.poll() is None:
            now = time.monotonic()
            if up_seen is None and any(line.startswith('up in ') for line in lines):
                up_seen = now
            if up_seen is not None:
                for name, pid in node_pids(demo.pid).items():
                    sample = (now, cpu_seconds(pid))
                    if sample[1] > 0.0:
                        first.setdefault(name, sample)
                        last[name] = sample
            time.sleep(0.5)
    finally:
        stop(demo, 60.0)
        reader.join(5.0)
    cpu = {name: (last[name][1] - first[name][1]) / max(last[name][0] - first[name][0], 1e-9)
           for name in first}
    report['demo'] = {'cpu': cpu, 'exit_code': demo.returncode,
                      'steps': [line.rstrip() for line in lines if re.match(r'^\s*\|', line)],
                      'tail': [line.rstrip() for line in lines[-8:]]}


# -------------------------------------------------------------------------------------- report

def print_report(report: dict[str, Any]) -> None:
    idle = report['idle']
    cpu = idle['cpu']
    print('\nidle, per node (fraction of one core; floor = plain rclpy with the same topics)')
    print(f'{"node":20s} {"cpu":>7s} {"floor":>7s} {"ratio":>6s}  target')
    for name in (*SUPERVISOR, *DRIVERS, SIM):
        if name not in cpu:
            continue
        floor = cpu.get(f'floor_{name}', 0.0)
        ratio = cpu[name] / floor if floor > 0 else float('inf')
        if name in DRIVERS:
            target = f'ratio <= 1.5: {verdict(ratio <= 1.5)}'
        elif name == 'mode_manager':
            target = f'cpu <= 0.10: {verdict(cpu[name] <= 0.10)}'
        else:
            target = f'cpu <= 0.10: {verdict(cpu[name] <= 0.10)}'
        print(f'{name:20s} {cpu[name]:7.3f} {floor:7.3f} {ratio:6.2f}  {target}')
    stack = sum(cpu[n] for n in (*SUPERVISOR, *DRIVERS) if n in cpu)
    floors = sum(cpu.get(f'floor_{n}', 0.0) for n in (*SUPERVISOR, *DRIVERS))
    print(f'{"stack without sim":20s} {stack:7.3f} {floors:7.3f} '
          f'{stack / floors if floors else float("inf"):6.2f}  cpu <= 0.30: '
          f'{verdict(stack <= 0.30)}')

    def rates(label: str, window: dict[str, Any]) -> None:
        print(f'\n{label}: rates')
        for topic, nominal in (('/jamming/heartbeat', 10.0), ('/grasper_state', 10.0)):
            figures = window['topics'].get(topic)
            if figures is None:
                print(f'  {topic}: not seen')
                continue
            ok_mean = abs(figures['mean_hz'] - nominal) <= 0.01 * nominal
            ok_gap = figures['worst_gap_s'] <= 2.0 / nominal
            print(f'  {topic:28s} mean {figures["mean_hz"]:7.3f} Hz (nominal {nominal:.0f}: '
                  f'{verdict(ok_mean)}), worst gap {figures["worst_gap_s"] * 1e3:6.1f} ms '
                  f'(<= {2000 / nominal:.0f} ms: {verdict(ok_gap)})')
        for topic, figures in sorted(window['topics'].items()):
            if topic.startswith(FLOOR_PREFIX) or not topic.endswith('/state'):
                continue
            print(f'  {topic:28s} mean {figures["mean_hz"]:7.3f} Hz, worst gap '
                  f'{figures["worst_gap_s"] * 1e3:6.1f} ms')
        if window['poll_timeouts']:
            print('  poll timeouts in the window: ' + ', '.join(
                f'{k} {v}' for k, v in sorted(window['poll_timeouts'].items())))
    rates('idle', idle)
    if 'loaded' in report:
        rates('loaded (one core busy)', report['loaded'])
        total = sum(report['loaded']['poll_timeouts'].values())
        print(f'  poll timeouts under load: {total} (target 0: {verdict(total == 0)})')
    if 'demo' in report:
        demo = report['demo']
        print(f'\ndemo (exit code {demo["exit_code"]}): mean CPU per node over the run')
        for name, value in sorted(demo['cpu'].items()):
            print(f'  {name:20s} {value:7.3f}')
        stack = sum(v for n, v in demo['cpu'].items() if n != SIM)
        print(f'  {"stack without sim":20s} {stack:7.3f}  (<= 0.5: {verdict(stack <= 0.5)})')
        for line in demo['steps']:
            print('  ' + line)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='each CPU window, s')
    parser.add_argument('--rate-seconds', type=float, default=10.0,
                        help='how long topic rates are measured before the floors start, s')
    parser.add_argument('--skip-load', action='store_true', help='no loaded window')
    parser.add_argument('--skip-demo', action='store_true', help='no demo phase')
    parser.add_argument('--json', help='also write the figures to this JSON file')
    parser.add_argument('--floor', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.floor:
        return floor_main(args.floor)
    # Started in the background by a non-interactive shell, SIGINT is ignored and every child
    # would inherit that (then `jamming up` could not be stopped with it); SIGTERM ends the
    # bench through its finally blocks, which stop the stack.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, lambda _signo, _frame: sys.exit(143))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    lease = harness.lease_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    report: dict[str, Any] = {'domain_id': os.environ.get('ROS_DOMAIN_ID')}
    with tempfile.TemporaryDirectory(prefix='bench_idle_') as tmp:
        work = Path(tmp)
        idle_and_loaded(args, work, report)
        if not args.skip_demo:
            demo_phase(work, report)
    print_report(report)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
