"""Foxglove bridge overhead on the rig's full topic mix, and the operator page's redraw rate.

One run, one simulated stack (``jamming up --sim`` through tests/system_stack.py: sim_rig, every
driver, the mode manager), one ``foxglove_bridge`` process:

1. CPU: user + system time of the bridge process (``/proc/<pid>/stat``, all threads) over a
   window with a client connected but subscribed to nothing ("idle"), then over a window of the
   same length with a client subscribed to every advertised channel. Target: the subscribed
   window costs <= 5 % of one core. Printed by thread name too (the forwarding thread names
   itself ``foxglove-fwd``; ``foxglove_bridge`` is the node's executor; ``dds.*`` the
   middleware; ``tokio-rt-worker`` the WebSocket server).
   Floors, measured over the same window in child processes of their own (``--child floor``):
   (a) a plain rclpy process with raw subscriptions to the same topics, the same QoS (the
   bridge's rule over the offered profiles, depth 10) and the same executor (EventsExecutor),
   whose callback only counts; (b) the same process handing each message to a foxglove-sdk
   server's channel (``BaseChannel.log``, the cheapest way in) with one WebSocket client
   subscribed to every channel, no work of ours. Printed: the bridge's CPU over each floor,
   and what the target means against them (a bridge can be no cheaper than floor (b)).
2. Latency: for every message whose type starts with ``std_msgs/Header`` (read from the schema
   the bridge advertises), arrival time minus the header stamp (the publisher's wall clock at
   publish), at a WebSocket client (asyncio, speaking the protocol from the spec) and at a
   direct rclpy subscriber (SingleThreadedExecutor, raw) on the same topics over the same
   window, each in a child process of its own (``--child ws|direct``). Target:
   median(WebSocket) - median(direct) <= 5 ms. Also printed: the WebSocket path split at the
   frame's timestamp (the bridge's log time).
3. Page: chromium (Debian's, if installed) opens ``jamming view --no-bridge`` on the same
   bridge, loads 10 minutes of 10 Hz history into every plot (``jammingView.injectHistory``),
   shows the 10-minute window, and counts redraws over 5 s with the live stack streaming.
   Target: >= 10 redraws/s. Also printed: redraws per CPU second of all chromium processes
   (what the page sustains when it gets a core: on a loaded machine the wall rate is the
   scheduler's). Skipped, saying so, without chromium.

Run inside the workspace environment: ``source scripts/env.sh && python bench/bench_bridge.py``
(``--seconds S`` per CPU window, default 20; ``--profile OUT`` records the bridge with py-spy
over the forwarding window). Localhost discovery and a leased ROS_DOMAIN_ID. Figures, before
and after, with the machine's load: docs/live_view.md.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import shutil
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import harness  # noqa: E402  (tests/harness.py: domain lease, processes as `ros2 run`)

# The two measuring clients run as child processes of this script (``--child direct|ws``), in
# the parent's ROS domain: in one process their threads (and this one's, system_stack's ROS
# subscriptions) would hold the GIL against each other and delay what they time.
CHILD = '--child' in sys.argv
if not CHILD:
    LEASE = harness.lease_domain(200, 230)
    os.environ['ROS_DOMAIN_ID'] = str(LEASE.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)

import foxglove  # noqa: E402
import rclpy  # noqa: E402
from foxglove_client import SUBPROTOCOL, FoxgloveClient  # noqa: E402
from jamming_control.nodes.recorder_node import message_class, subscription_qos  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.task import Future  # noqa: E402
from system_stack import system_stack  # noqa: E402
from websockets.asyncio.client import connect as ws_connect  # noqa: E402

CPU_TARGET = 0.05
LATENCY_TARGET_S = 0.005
REDRAW_TARGET_HZ = 10.0
CHROMIUM = '/usr/bin/chromium'
CHROMIUM_FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                  '--no-first-run', '--disable-background-networking',
                  '--disable-component-update', '--disable-sync']


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return int(probe.getsockname()[1])


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of every thread of process ``pid`` so far, s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def thread_cpu_seconds(pid: int) -> dict[str, float]:
    """CPU time so far per thread name of process ``pid`` (threads of one name summed), s.

    Fast DDS names its threads ``dds.<kind>.<port or id>`` (``udp``, ``shm``, ``ev``, ...):
    they are summed per kind.
    """
    out: dict[str, float] = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            text = (task / 'stat').read_text()
        except OSError:
            continue  # the thread ended
        name = text[text.index('(') + 1:text.rindex(')')]
        if name.startswith('dds.'):  # Fast DDS: dds.<kind>.<port or id>; kinds kept apart
            name = 'dds.' + name.split('.')[1]
        fields = text.rsplit(')', 1)[1].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / os.sysconf(
            'SC_CLK_TCK')
    return out


def thread_shares(before: dict[str, float], after: dict[str, float],
                  seconds: float) -> dict[str, float]:
    """Share of one core per thread name between two :func:`thread_cpu_seconds`."""
    return {name: (value - before.get(name, 0.0)) / seconds for name, value in after.items()}


def thread_text(shares: dict[str, float]) -> str:
    """``name x.xx %, ...`` largest first, with the middleware's threads (dds.*) summed too."""
    middleware = sum(share for name, share in shares.items() if name.startswith('dds.'))
    return ', '.join(f'{name} {share * 100:.2f} %' for name, share in
                     sorted(shares.items(), key=lambda item: -item[1]) if share >= 0.0005) + (
        f' (middleware dds.* together {middleware * 100:.2f} %)')


def browser_cpu_seconds() -> float:
    """CPU time so far of every chromium process descending from this one, s."""
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    total, todo = 0.0, list(children.get(os.getpid(), []))
    while todo:
        pid = todo.pop()
        todo += children.get(pid, [])
        try:
            if b'chromium' in Path(f'/proc/{pid}/cmdline').read_bytes():
                total += cpu_seconds(pid)
        except OSError:
            continue
    return total


def start_profile(out: Path | None, pid: int, seconds: float) -> subprocess.Popen[bytes] | None:
    """py-spy recording ``pid`` for ``seconds`` into ``out`` (collapsed stacks), if asked."""
    if out is None:
        return None
    spy = os.environ.get('PY_SPY') or shutil.which('py-spy')
    if spy is None:
        raise SystemExit('bench: --profile needs py-spy (set PY_SPY to its path)')
    return subprocess.Popen([spy, 'record', '--pid', str(pid), '--duration',
                             str(int(seconds)), '--rate', '200', '--threads', '--format', 'raw',
                             '--output', str(out), '--nonblocking'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def starts_with_header(schema: str) -> bool:
    for line in schema.splitlines():
        text = line.split('#', 1)[0].strip()
        if text:
            return text.split()[0] in ('std_msgs/Header', 'std_msgs/msg/Header')
    return False


def stamp_ns(payload: bytes) -> int:
    """The header stamp of a little-endian CDR payload whose first field is a Header."""
    sec, nanosec = struct.unpack_from('<iI', payload, 4)
    return sec * 1_000_000_000 + nanosec


class Direct:
    """Raw rclpy subscriptions on ``topics``, spun by a thread: latency per message."""

    def __init__(self, topics: dict[str, str]) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        # No parameter services: the bridge would ask this node for its parameters too.
        self.node = Node('bench_bridge_direct', context=self.context,
                         start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.latencies: list[float] = []
        self.recording = False
        self.count = 0
        for topic, type_name in topics.items():
            offered = [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]
            self.node.create_subscription(message_class(type_name), topic, self._store,
                                          subscription_qos(offered, 100), raw=True)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin)
        self._thread.start()

    def _store(self, data: bytes) -> None:
        if self.recording:
            self.latencies.append((time.time_ns() - stamp_ns(data)) / 1e9)
            self.count += 1

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


class Floor:
    """A floor for the bridge's CPU: what any rclpy process pays to receive the same messages.

    Raw subscriptions to ``topics`` ({topic: type}) with the QoS the bridge would choose
    (``subscription_qos`` over the offered profiles, depth 10), spun by rclpy's EventsExecutor
    (the bridge's forwarder's), on a node without parameter services or rosout. Without
    ``schemas`` the callback only counts; with ``schemas`` ({topic: (name, encoding, text)}) a
    foxglove-sdk server on a free port gets one channel per topic and the callback is the
    channel's ``BaseChannel.log`` (no Python frame per message). :meth:`spin` runs in the
    calling thread until ``stop()`` returns true (checked once a second).
    """

    def __init__(self, topics: dict[str, str], schemas: dict[str, list[str]] | None) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('bench_bridge_floor_fox' if schemas else 'bench_bridge_floor_raw',
                         context=self.context, start_parameter_services=False,
                         enable_rosout=False)
        self.count = 0
        self.server: Any = None
        self.channel_ids: dict[int, str] = {}
        deadline = time.monotonic() + 10.0
        offered: dict[str, list[Any]] = {}
        for topic in topics:  # the bridge subscribes once it sees the publishers: the same
            while not (infos := self.node.get_publishers_info_by_topic(topic)) and (
                    time.monotonic() < deadline):
                time.sleep(0.05)
            offered[topic] = [info.qos_profile for info in infos]
        callbacks: dict[str, Callable[[bytes], Any]] = {t: self._count for t in topics}
        if schemas:
            self.fox_context = foxglove.Context()  # kept: its channels go with it
            self.server = foxglove.start_server(
                name='bench floor', host='127.0.0.1', port=0, supported_encodings=['cdr'],
                context=self.fox_context, message_backlog_size=1024)
            for topic, (name, encoding, text) in schemas.items():
                channel = foxglove.Channel(
                    topic, schema=foxglove.Schema(name=name, encoding=encoding,
                                                  data=text.encode()),
                    message_encoding='cdr', context=self.fox_context)
                self.channel_ids[channel.id()] = topic
                callbacks[topic] = channel.base.log
        for topic, type_name in topics.items():
            self.node.create_subscription(message_class(type_name), topic, callbacks[topic],
                                          subscription_qos(offered[topic], 10), raw=True)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _count(self, _data: bytes) -> None:
        self.count += 1

    def spin(self, stop: Callable[[], bool]) -> None:
        while not stop():
            self.executor.spin_until_future_complete(Future(), timeout_sec=1.0)

    def close(self) -> None:
        if self.server is not None:
            self.server.stop()
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def child(kind: str, config_json: str) -> int:
    """``--child direct|ws CONFIG``: subscribe, say ``ready``; record between start and stop.

    Lines on stdin drive it (``start``, ``stop``); after ``stop`` it prints one JSON line of
    results. ``direct``: CONFIG is {topic: type} of the stamped topics, the result the
    latencies (s) of a plain rclpy subscriber. ``ws``: CONFIG is {"url", "channels": {id:
    topic}, "timed": [topic]}, it subscribes to every channel, the result the frame count and,
    for the stamped topics, the latencies (s) to the frame, to the bridge's log time, and from
    it to the frame.
    """
    config = json.loads(config_json)
    commands: deque[str] = deque()

    def read_commands() -> None:
        for line in sys.stdin:
            commands.append(line.strip())
        commands.append('stop')

    if kind == 'floor':
        floor = Floor(config['topics'], config['schemas'])
        try:
            ready = {'port': floor.server.port if floor.server else None,
                     'channels': floor.channel_ids}
            print('ready ' + json.dumps(ready), flush=True)
            threading.Thread(target=read_commands, daemon=True).start()
            floor.spin(lambda: 'start' in commands)
            count0 = floor.count
            floor.spin(lambda: 'stop' in commands)
            print(json.dumps({'messages': floor.count - count0}), flush=True)
            return 0
        finally:
            floor.close()
    if kind == 'direct':
        direct = Direct(config)
        try:
            print('ready', flush=True)
            threading.Thread(target=read_commands, daemon=True).start()
            while 'start' not in commands:
                time.sleep(0.01)
            direct.recording = True
            while 'stop' not in commands:
                time.sleep(0.01)
            direct.recording = False
            print(json.dumps({'latency': direct.latencies}), flush=True)
            return 0
        finally:
            direct.close()
    return asyncio.run(ws_child(config, commands, read_commands))


async def ws_child(config: dict[str, Any], commands: deque[str],
                   read_commands: Callable[[], None]) -> int:
    """The ``ws`` child: one asyncio task reads frames, stamping each as the loop gets it.

    asyncio, not the thread-based client of the tests: there a frame is parsed in the
    connection's thread and handed to the caller's, two wake-ups per frame that a loaded
    machine delays, and that delay is the instrument's, not the bridge's.
    """
    timed = set(config['timed'])
    topic_of = {n: topic for n, topic in enumerate(config['channels'].values(), 1)}
    frames: list[tuple[int, int, bytes, int]] = []
    recording = False
    async with ws_connect(config['url'], subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': n, 'channelId': int(cid)}
            for n, cid in enumerate(config['channels'], 1)]}))

        async def read() -> None:
            async for message in ws:
                arrived = time.time_ns()
                if recording and isinstance(message, bytes) and message[0] == 0x01:
                    subscription, stamp = struct.unpack_from('<IQ', message, 1)
                    frames.append((subscription, stamp, message[13:33], arrived))

        reader = asyncio.create_task(read())
        await asyncio.sleep(3.0)  # subscriptions made, latched messages through
        print('ready', flush=True)
        threading.Thread(target=read_commands, daemon=True).start()
        while 'start' not in commands:
            await asyncio.sleep(0.02)
        recording = True
        while 'stop' not in commands:
            await asyncio.sleep(0.02)
        recording = False
        reader.cancel()
    stamped = [f for f in frames if topic_of.get(f[0]) in timed]
    print(json.dumps({
        'frames': len(frames),
        'latency': [(arrived - stamp_ns(head)) / 1e9 for _s, _t, head, arrived in stamped],
        # The frame's own timestamp is the bridge's log time: the split.
        'to_bridge': [(t - stamp_ns(head)) / 1e9 for _s, t, head, _a in stamped],
        'to_client': [(arrived - t) / 1e9 for _s, t, _h, arrived in stamped]}), flush=True)
    return 0


class ChildProcess:
    """A :func:`child` of this script: started, :meth:`wait_ready`, ``start``, ``stop``."""

    def __init__(self, kind: str, config: object) -> None:
        self.kind = kind
        self.process = subprocess.Popen(
            [sys.executable, __file__, '--child', kind, json.dumps(config)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.process.stdout is not None and self.process.stdin is not None
        self._in, self._out = self.process.stdin, self.process.stdout
        self.pid = self.process.pid
        self.ready: dict[str, Any] = {}
        self.results: dict[str, Any] = {}

    def wait_ready(self) -> ChildProcess:
        """Block until the child says ``ready`` (keeping what it says after the word)."""
        word, _, rest = self._out.readline().strip().partition(' ')
        if word != 'ready':
            raise SystemExit(f'bench: the {self.kind} child did not start')
        self.ready = json.loads(rest) if rest else {}
        return self

    def send(self, command: str) -> None:
        self._in.write(command + '\n')
        self._in.flush()

    def stop(self) -> dict[str, Any]:
        self.send('stop')
        self.results = json.loads(self._out.readline())
        return self.results

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._in.close()
        try:
            self.process.wait(10.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def measure_page(bridge_port: int, base: Path) -> dict[str, float] | None:
    if not (os.access(CHROMIUM, os.X_OK) and shutil.which('chromium')):
        print('page: skipped: Debian chromium is not installed (apt-get install chromium)')
        return None
    port = free_port()
    view = harness.start_executable('jamming_control', 'jamming', [
        'view', '--no-bridge', '--port', str(port), '--bridge-port', str(bridge_port)],
        base / 'logs', name='jamming_view')
    try:
        if not harness.wait_until(lambda: 'operator page:' in view.log(), 30.0):
            raise SystemExit(f'bench: jamming view did not start:\n{view.tail()}')
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM,
                                                 args=CHROMIUM_FLAGS)
            try:
                page = browser.new_page(viewport={'width': 1400, 'height': 1100})
                page.goto(f'http://127.0.0.1:{port}/')
                page.wait_for_function(
                    '() => document.querySelector("#connection").textContent === "connected"',
                    timeout=30_000)
                page.evaluate('() => window.jammingView.injectHistory(600)')
                page.click('button[data-span="600"]')
                points = page.evaluate('() => Object.values(window.jammingView.plots)'
                                       '.reduce((n, p) => n + p.points(), 0)')
                draws0 = page.evaluate('() => window.jammingView.plots.pressure.draws')
                cpu0 = browser_cpu_seconds()
                time.sleep(5.0)
                draws1 = page.evaluate('() => window.jammingView.plots.pressure.draws')
                browser_cpu = browser_cpu_seconds() - cpu0
                one_draw_ms = page.evaluate(
                    '() => { const p = window.jammingView.plots.pressure; const t = '
                    'performance.now(); for (let i = 0; i < 20; i++) p.draw(Date.now() / 1000,'
                    ' 600); return (performance.now() - t) / 20; }')
            finally:
                browser.close()
    finally:
        view.stop()
    redraws = draws1 - draws0
    return {'points': float(points), 'redraw_hz': redraws / 5.0,
            'pressure_draw_ms': float(one_draw_ms),
            'redraws_per_cpu_s': redraws / browser_cpu if browser_cpu > 0 else float('inf')}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='length of each CPU window')
    parser.add_argument('--profile', type=Path, default=None,
                        help='also record the bridge with py-spy (PY_SPY or py-spy on PATH) '
                        'over the forwarding window into this collapsed-stack file (the CPU '
                        'figure of such a run includes the sampling)')
    args = parser.parse_args()
    base = Path(tempfile.mkdtemp(prefix='bench_bridge_'))
    failures = []
    try:
        with system_stack(base) as _stack:
            port = free_port()
            bridge = harness.start_executable(
                'jamming_control', 'foxglove_bridge',
                ['--ros-args', '-p', f'port:={port}'], base / 'logs', name='foxglove_bridge')
            clients: list[ChildProcess] = []
            try:
                if not harness.wait_until(lambda: 'listening on' in bridge.log(), 30.0):
                    raise SystemExit(f'bench: the bridge did not start:\n{bridge.tail()}')
                with FoxgloveClient(f'ws://127.0.0.1:{port}') as client:
                    # Every topic of the running stack advertised: no new one for 3 s.
                    seen, settled = -1, time.monotonic()
                    while time.monotonic() - settled < 3.0:
                        client.pump(0.5)
                        if len(client.channels) != seen:
                            seen, settled = len(client.channels), time.monotonic()
                    channels = dict(client.channels)
                    timed = {c['topic']: c['schemaName'] for c in channels.values()
                             if starts_with_header(c['schema'])}
                    print(f'bridge: {len(channels)} channels advertised, {len(timed)} with a '
                          'header stamp')
                    time.sleep(2.0)
                    cpu0, t0 = cpu_seconds(bridge.pid), time.monotonic()
                    idle_threads0 = thread_cpu_seconds(bridge.pid)
                    client.pump(args.seconds)
                    idle_s = time.monotonic() - t0
                    idle = (cpu_seconds(bridge.pid) - cpu0) / idle_s
                    idle_threads = thread_shares(idle_threads0, thread_cpu_seconds(bridge.pid),
                                                 idle_s)

                floor_topics = {c['topic']: c['schemaName'] for c in channels.values()}
                clients.append(ChildProcess('direct', timed))
                clients.append(ChildProcess('ws', {
                    'url': f'ws://127.0.0.1:{port}', 'timed': sorted(timed),
                    'channels': {str(cid): c['topic'] for cid, c in channels.items()}}))
                clients.append(ChildProcess('floor', {'topics': floor_topics, 'schemas': None}))
                clients.append(ChildProcess('floor', {'topics': floor_topics, 'schemas': {
                    c['topic']: [c['schemaName'], c['schemaEncoding'], c['schema']]
                    for c in channels.values()}}))
                for measuring in clients:
                    measuring.wait_ready()
                floor_fox = clients[3].ready
                clients.append(ChildProcess('ws', {
                    'url': f'ws://127.0.0.1:{floor_fox["port"]}', 'timed': sorted(timed),
                    'channels': floor_fox['channels']}).wait_ready())
                measured = {'bridge': bridge.pid, 'floor (a)': clients[2].pid,
                            'floor (b)': clients[3].pid}
                for measuring in clients:
                    measuring.send('start')
                cpu0 = {name: cpu_seconds(pid) for name, pid in measured.items()}
                threads0 = {name: thread_cpu_seconds(pid) for name, pid in measured.items()}
                t0 = time.monotonic()
                spy = start_profile(args.profile, bridge.pid, args.seconds)
                time.sleep(args.seconds)
                if spy is not None:
                    spy.wait(30.0)
                busy_s = time.monotonic() - t0
                cpu = {name: (cpu_seconds(pid) - cpu0[name]) / busy_s
                       for name, pid in measured.items()}
                threads = {name: thread_shares(threads0[name], thread_cpu_seconds(pid), busy_s)
                           for name, pid in measured.items()}
                load = os.getloadavg()[0]
                direct, ws, floor_a, _floor_b, ws_floor = (m.stop() for m in clients)
            finally:
                for measuring in clients:
                    measuring.close()
                try:
                    page = measure_page(port, base)
                finally:
                    bridge.stop()
    finally:
        shutil.rmtree(base, ignore_errors=True)
        LEASE.release()

    frames = int(ws['frames'])
    ws_latency, to_bridge, to_client = ws['latency'], ws['to_bridge'], ws['to_client']
    direct_latency = direct['latency']
    busy = cpu['bridge']
    print(f'forwarded: {frames} messages in {busy_s:.1f} s ({frames / busy_s:.0f} msg/s) on '
          f'{len(channels)} channels; floor (a) took {floor_a["messages"] / busy_s:.0f} msg/s, '
          f'floor (b)\'s client got {ws_floor["frames"] / busy_s:.0f} msg/s')
    print(f'bridge CPU: idle (no client) {idle * 100:.2f} % of one core; forwarding everything '
          f'{busy * 100:.2f} % (target <= {CPU_TARGET * 100:.0f} %)')
    print('  by thread: ' + thread_text(threads['bridge']))
    print('  idle, by thread: ' + thread_text(idle_threads))
    print(f'floor (a), plain rclpy raw subscriber (EventsExecutor, same topics and QoS): '
          f'{cpu["floor (a)"] * 100:.2f} %; by thread: {thread_text(threads["floor (a)"])}')
    print(f'floor (b), (a) + foxglove-sdk server, BaseChannel.log, one client: '
          f'{cpu["floor (b)"] * 100:.2f} %; by thread: {thread_text(threads["floor (b)"])}')
    print(f'  bridge / floor (a) = {busy / cpu["floor (a)"]:.2f}, bridge / floor (b) = '
          f'{busy / cpu["floor (b)"]:.2f}; the bridge\'s own cost above floor (b): '
          f'{(busy - cpu["floor (b)"]) * 100:+.2f} points')
    print(f'  machine load average during the run: {load:.1f} on {os.cpu_count()} cores')
    if busy <= CPU_TARGET:
        print('  verdict: CPU target met')
    elif cpu['floor (b)'] > CPU_TARGET:
        print(f'  verdict: CPU target missed, and below the floor: receiving these messages '
              f'with rclpy and handing them to foxglove-sdk alone costs '
              f'{cpu["floor (b)"] * 100:.2f} % > {CPU_TARGET * 100:.0f} %')
        failures.append('CPU (below the floor)')
    else:
        print(f"  verdict: CPU target missed by the bridge's own cost (floor (b) "
              f'{cpu["floor (b)"] * 100:.2f} % fits the target)')
        failures.append('CPU')
    if ws_floor['latency']:
        print(f'  floor (b) latency publish -> frame, median: '
              f'{statistics.median(ws_floor["latency"]) * 1000:.2f} ms')
    direct_median = statistics.median(direct_latency) if direct_latency else 0.0
    ws_median = statistics.median(ws_latency) if ws_latency else float('inf')
    added = ws_median - direct_median
    print(f'latency publish -> arrival, median over the header-stamped topics: direct rclpy '
          f'{direct_median * 1000:.2f} ms ({len(direct_latency)} msgs), WebSocket '
          f'frame {ws_median * 1000:.2f} ms ({len(ws_latency)} msgs): the bridge adds '
          f'{added * 1000:.2f} ms (target <= {LATENCY_TARGET_S * 1000:.0f} ms)')
    if to_bridge:
        print(f'  WebSocket path, medians: publish -> the bridge logs it '
              f'{statistics.median(to_bridge) * 1000:.2f} ms, -> frame at the client '
              f'{statistics.median(to_client) * 1000:.2f} ms')
    if added > LATENCY_TARGET_S:
        failures.append('latency')
    if page is not None:
        print(f'page: {page["points"]:.0f} points of history in its plots (10 min at 10 Hz), '
              f'10-minute window redrawn at {page["redraw_hz"]:.1f} Hz (target >= '
              f'{REDRAW_TARGET_HZ:.0f} Hz); one pressure-plot draw {page["pressure_draw_ms"]:.2f}'
              f' ms wall; chromium spent its CPU at {page["redraws_per_cpu_s"]:.0f} full redraws'
              ' (5 plots, live data decoded) per CPU second')
        if page['redraw_hz'] < REDRAW_TARGET_HZ:
            failures.append('page redraw')
    print('bench_bridge: ' + ('all targets met' if not failures else
                              'MISSED: ' + ', '.join(failures)))
    return 1 if failures else 0


if __name__ == '__main__':
    if CHILD:
        at = sys.argv.index('--child')
        raise SystemExit(child(sys.argv[at + 1], sys.argv[at + 2]))
    raise SystemExit(main())
