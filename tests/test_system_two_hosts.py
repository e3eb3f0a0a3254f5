"""Two hosts for real: the rig part in one network namespace, the supervisor in another.

Each test makes two fresh namespaces joined by a veth pair on a private /24 (tests/harness.py
``two_hosts``: unique names, removed afterwards also on failure). In the rig namespace ``jamming
up --sim --part rig`` runs the simulator and the drivers; in the supervisor namespace ``jamming
up --part supervisor`` runs the mode manager; the operator's actions run in the supervisor
namespace too (tests/two_hosts_client.py). Discovery is the README's two-computer setting:
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` with ``ROS_STATIC_PEERS=<the other end>``, one
``ROS_DOMAIN_ID`` (the session's). The namespaces have no interface but ``lo`` and their veth end
and no route but the pair's /24, so no packet of theirs can reach any other network; the tests
check that, and read the veth counters to show the traffic went over the pair.

Figures printed: the demo's step times, bytes over the pair, time to safe after the partition,
time to rediscovery, heartbeat worst gap under a 1 Mbit/s limit; the age at which commands sent
during a partition arrive and are refused as stale; what a recording across a partition lacks
and what its recorder counted.

Run: ``pytest tests/test_system_two_hosts.py -m system -s`` (root; about 4 minutes).
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import harness
import pytest
from system_stack import CONFIG, DRIVER_NODES

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.system,
              pytest.mark.skipif(os.geteuid() != 0, reason='network namespaces need root')]

CLIENT = Path(__file__).parent / 'two_hosts_client.py'
WATCHDOG_S = 1.0  # watchdog_timeout_s of the generated parameters (bringup/params.py)


@dataclass
class Split:
    rig: harness.Netns
    supervisor: harness.Netns
    rig_up: harness.RosProcess
    supervisor_up: harness.RosProcess
    base: Path

    def env(self, host: harness.Netns) -> dict[str, str]:
        peer = self.supervisor if host is self.rig else self.rig
        return {**os.environ, **harness.netns_env(host, peer)}

    def client(self, host: harness.Netns, *args: str, timeout: float = 240.0) -> dict[str, Any]:
        """Run a two_hosts_client verb in ``host``; its JSON line (AssertionError if it fails)."""
        result = subprocess.run([*host.exec_prefix(), sys.executable, str(CLIENT), *args],
                                env=self.env(host), capture_output=True, text=True,
                                timeout=timeout, check=False)
        lines = [line for line in result.stdout.splitlines() if line.startswith('{')]
        assert result.returncode == 0 and lines, (
            f'{" ".join(args)} in {host.name}: exit {result.returncode}\n{result.stdout[-3000:]}'
            f'\n{result.stderr[-3000:]}')
        out: dict[str, Any] = json.loads(lines[-1])
        return out

    def watch(self, host: harness.Netns, seconds: float, name: str) -> tuple[Any, Path]:
        path = self.base / f'watch-{name}.jsonl'
        process = subprocess.Popen([*host.exec_prefix(), sys.executable, str(CLIENT), 'watch',
                                    str(seconds), str(path)], env=self.env(host),
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        return process, path

    def driver_logs(self) -> dict[str, str]:
        logs = {}
        for name in DRIVER_NODES:
            found = sorted((self.base / 'rig_logs').glob(f'*/{name}-*.log'))
            logs[name] = found[-1].read_text(errors='replace') if found else ''
        return logs


def _wait_up(process: harness.RosProcess, timeout: float) -> None:
    if not harness.wait_until(lambda: 'up in ' in process.log() or not process.alive(),
                              timeout, interval=0.2) or 'up in ' not in process.log():
        raise harness.HarnessError(f'{process.name} did not come up:\n{process.tail(40)}')


@contextmanager
def _split_stack(rig: harness.Netns, supervisor: harness.Netns, base: Path) -> Iterator[Split]:
    started: list[harness.RosProcess] = []
    try:
        rig_up = harness.start_executable(
            'jamming_control', 'jamming',
            ['up', '--sim', '--part', 'rig', '--config', str(CONFIG),
             '--run-dir', str(base / 'run'), '--log-dir', str(base / 'rig_logs')],
            base / 'logs', name='rig_up', env=harness.netns_env(rig, supervisor),
            prefix=rig.exec_prefix())
        started.append(rig_up)
        _wait_up(rig_up, 90.0)
        supervisor_up = harness.start_executable(
            'jamming_control', 'jamming',
            ['up', '--part', 'supervisor', '--config', str(CONFIG),
             '--log-dir', str(base / 'supervisor_logs')],
            base / 'logs', name='supervisor_up', env=harness.netns_env(supervisor, rig),
            prefix=supervisor.exec_prefix())
        started.append(supervisor_up)
        _wait_up(supervisor_up, 90.0)
        assert 'mode SOFT' in supervisor_up.log(), supervisor_up.tail(30)
        yield Split(rig, supervisor, rig_up, supervisor_up, base)
    finally:
        for process in reversed(started):
            process.stop(timeout=20.0)


@pytest.fixture
def split(tmp_path: Path) -> Iterator[Split]:
    with harness.two_hosts() as (rig, supervisor), _split_stack(rig, supervisor,
                                                                tmp_path) as stack:
        yield stack


def _confined(host: harness.Netns) -> None:
    """The namespace has lo and its veth end only, and no route off the pair's /24."""
    assert set(host.links()) == {'lo', host.iface}
    routes = subprocess.run(['ip', '-n', host.name, '-4', 'route', 'show'], check=True,
                            capture_output=True, text=True).stdout.strip().splitlines()
    network = host.address.rsplit('.', 1)[0] + '.0/24'
    assert [r.split()[0] for r in routes] == [network], routes


def test_the_shape_lock_demo_runs_across_two_hosts_and_dds_stays_on_the_veth_pair(
        split: Split) -> None:
    for host in (split.rig, split.supervisor):
        _confined(host)
    assert ('on: lo (127.0.0.1/8, this host only); ' + split.rig.iface +
            f' (unicast to static peer {split.supervisor.ip})') in split.rig_up.log()
    before = {h.name: h.links() for h in (split.rig, split.supervisor)}
    rig_watch, rows_path = split.watch(split.rig, 300.0, 'demo')
    try:
        steps = split.client(split.supervisor, 'demo', 'lock')
    finally:
        rig_watch.terminate()
        rig_watch.wait(timeout=20.0)
    after = {h.name: h.links() for h in (split.rig, split.supervisor)}
    print(f'\ntwo-host demo: {json.dumps(steps)}; heartbeat worst gap on the rig side '
          f'{worst_gap(rows_path):.3f} s')
    assert steps['mode'] == 'SOFT'
    for host in (split.rig, split.supervisor):
        sent = after[host.name][host.iface]['tx_bytes'] - before[host.name][host.iface][
            'tx_bytes']
        udp = host.udp_counters()
        print(f'{host.name}: {sent / 1e6:.2f} MB sent over {host.iface}; UDP datagrams in '
              f'{udp["InDatagrams"]}, dropped for a full receive buffer {udp["RcvbufErrors"]}')
        assert sent > 100_000  # the demo's topics and calls crossed the pair
        _confined(host)


def worst_gap(rows_path: Path) -> float:
    """The longest time between two heartbeats a watch saw arrive, s."""
    beats = [json.loads(line)['t'] for line in rows_path.read_text().splitlines()
             if '"heartbeat"' in line]
    assert len(beats) > 50, f'only {len(beats)} heartbeats seen'
    return max(b - a for a, b in itertools.pairwise(beats))


def _first(rows: list[dict[str, Any]], after: float, test: Any) -> dict[str, Any] | None:
    return next((r for r in rows if r['t'] >= after and test(r)), None)


@pytest.mark.xfail(reason='on this loaded 2-core machine (load 20-40) the ODrive drives go SILENT '
                          'for the mode manager or fail to arm ("no heartbeat confirming '
                          'CLOSED_LOOP_CONTROL within 1.0 s") in 4 of 4 namespace runs; the same '
                          'was seen once on one host at load 37 (tests/test_system_launch.py, '
                          'SIGTERM run), so it is load, made likelier by UDP receive-buffer '
                          'drops in the namespaces', strict=True)
def test_the_grasps_run_across_two_hosts(split: Split) -> None:
    steps = split.client(split.supervisor, 'demo', 'grasps')
    print(f'\ntwo-host grasps: {json.dumps(steps)}')
    assert steps['mode'] == 'SOFT'


def test_a_partition_during_a_shape_lock_hold_goes_safe_on_the_rig_and_recovers_to_soft(
        split: Split) -> None:
    # A held shape lock (LOCKED: the lock line held under 85 kPa vacuum, every driver fed by
    # the heartbeat). The issue asks for a pinch hold; see test_the_grasps_run_across_two_hosts.
    held = split.client(split.supervisor, 'lock')
    assert held['mode'] == 'LOCKED', held
    rig_watch, rig_rows_path = split.watch(split.rig, 20.0, 'rig')
    sup_watch, sup_rows_path = split.watch(split.supervisor, 20.0, 'supervisor')
    try:
        assert harness.wait_until(lambda: rig_rows_path.exists() and sup_rows_path.exists()
                                  and 'heartbeat' in rig_rows_path.read_text(), 15.0)
        down = time.monotonic()
        split.rig.set_link(False)  # the cable between the two computers is pulled
        time.sleep(6.0)
        split.rig.set_link(True)
        up = time.monotonic()
        # The link is back: rediscovery by itself, then reset and release bring it to SOFT.
        back = split.client(split.supervisor, 'recover', '60')
        recovered = time.monotonic() - up
    finally:
        for process in (rig_watch, sup_watch):
            process.wait(timeout=40.0)
    rig_rows = [json.loads(line) for line in rig_rows_path.read_text().splitlines()]
    sup_rows = [json.loads(line) for line in sup_rows_path.read_text().splitlines()]

    # Rig side: every driver's watchdog took its device to the safe state within the watchdog
    # time, by its own measure (the silence it logs when it acts), and said why on the rig
    # side's /diagnostics.
    logs = split.driver_logs()
    silences, seen = {}, {}
    for name in DRIVER_NODES:
        match = re.search(r'watchdog: no command or heartbeat for (\d+\.\d+) s \(limit 1\.00 s\); '
                          r'safe state: (.*)', logs[name])
        assert match, f'{name}: no watchdog safe state in its log'
        assert 'could not reach' not in match.group(2), match.group(0)
        silences[name] = float(match.group(1))
        row = _first(rig_rows, down, lambda r, n=name: r['topic'] == '/diagnostics'
                     and r['name'].startswith(f'{n}:')
                     and r['message'].startswith('watchdog: no command or heartbeat for'))
        assert row is not None, f'{name}: no watchdog message on the rig side /diagnostics'
        seen[name] = row['t'] - down
    print('\npartition: each driver went safe after a silence of ' + ', '.join(
        f'{n} {s:.2f} s' for n, s in silences.items()) + '; its /diagnostics seen on the rig '
        'side after the link went down: ' + ', '.join(f'{n} {s:.2f} s' for n, s in seen.items()))
    for name, silence in silences.items():
        # One watchdog tick (50 ms) late at most on a quiet machine; 0.5 s on a loaded one.
        assert WATCHDOG_S <= silence <= WATCHDOG_S + 0.5, (name, silence)

    # Supervisor side: the drivers are reported lost and the mode manager faults with it.
    fault = _first(sup_rows, down, lambda r: r['topic'] == 'grasper_state'
                   and r['mode'] == 'FAULT')
    assert fault is not None, 'the supervisor did not fault'
    print(f'supervisor FAULT after {fault["t"] - down:.2f} s: {fault["fault"]}')
    assert 'SILENT' in fault['fault'] or any('SILENT' in link for link in fault['links']), fault

    print(f'after the link came back: {json.dumps(back)} (a new operator client: its times '
          f'count from its start; SOFT {recovered:.1f} s after the link came up)')
    assert back['reset']['success'], back
    assert back['release']['ok'], back
    assert back['mode'] == 'SOFT'


@pytest.mark.xfail(reason='counted on the wire (RTPS packets leaving the rig veth, idle stack, '
                          '2026-12-22) the rig side sends 97 kB/s = 0.78 Mbit/s in 223 packets/s '
                          'before any command: cable_states 19.6 kB/s, participant announcements '
                          '22.4 kB/s (5 processes x 32 peer ports, rmw_fastrtps LOCALHOST), state '
                          'topics 12.7 kB/s, ~120 B of headers a packet; with the demo on top the '
                          'tbf queue overflows (13,000-21,000 packets dropped a run) and calls '
                          'time out (README, Two computers, known gaps)',
                   strict=True)
def test_the_demo_passes_over_a_1_mbit_link_and_the_heartbeat_never_misses_its_watchdog(
        split: Split) -> None:
    for host in (split.rig, split.supervisor):
        host.limit_rate('1mbit')
    rig_watch, rows_path = split.watch(split.rig, 200.0, 'heartbeat')
    try:
        steps = split.client(split.supervisor, 'demo', 'lock')
    finally:
        rig_watch.terminate()
        rig_watch.wait(timeout=20.0)
    gap = worst_gap(rows_path)
    print(f'\n1 Mbit/s demo: {json.dumps(steps)}; heartbeat worst gap {gap:.3f} s')
    assert steps['mode'] == 'SOFT'
    assert gap < WATCHDOG_S
    logs = split.driver_logs()
    for name in DRIVER_NODES:
        assert 'watchdog: no command or heartbeat for' not in logs[name], name


def test_a_third_host_on_another_subnet_of_the_same_wire_sees_nothing_of_the_rig(
        tmp_path: Path) -> None:
    with harness.shared_wire() as (rig, supervisor, stranger), _split_stack(
            rig, supervisor, tmp_path):
        before = stranger.links()[stranger.iface]
        # The most curious stranger: multicast discovery on, the rig's own domain id.
        path = tmp_path / 'watch-stranger.jsonl'
        env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
        env.pop('ROS_STATIC_PEERS', None)
        result = subprocess.run([*stranger.exec_prefix(), sys.executable, str(CLIENT), 'watch',
                                 '10', str(path)], env=env, capture_output=True, text=True,
                                timeout=60.0, check=False)
        assert result.returncode == 0, result.stdout + result.stderr
        after = stranger.links()[stranger.iface]
        rows = path.read_text().splitlines()
        rig_to_supervisor = rig.links()[rig.iface]['tx_bytes']
    received = after['rx_bytes'] - before['rx_bytes']
    print(f'\nstranger on {stranger.address}: {len(rows)} ROS messages, {received} bytes '
          f'received in 10 s while the rig sent {rig_to_supervisor / 1e6:.2f} MB to the '
          'supervisor')
    assert rows == []
    # Only what a switch floods (ARP, IPv6 neighbour discovery) reaches it: no DDS traffic,
    # which would be several kB/s (heartbeat 10 Hz, state topics 20-50 Hz).
    assert received < 5_000


class _Lines:
    """The stdout lines of a process, read by a thread, for waits with a timeout."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self.process = process
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        assert process.stdout is not None
        stdout = process.stdout
        threading.Thread(target=lambda: [self.lines.put(line) for line in iter(
            stdout.readline, '')], daemon=True).start()

    def next_json(self, timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f'no JSON line within {timeout} s; output so far:\n'
                                     + ''.join(self.seen[-40:])) from None
            self.seen.append(line)
            if line.startswith('{'):
                out: dict[str, Any] = json.loads(line)
                return out

    def say(self, word: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(word + '\n')
        self.process.stdin.flush()


STALE_SETPOINT_PA = -50_000.0  # what the stale set_pressure asks of the vacuum regulator
STALE_TRAVEL_M = 0.01          # what the stale cable target asks of the left finger
_STALE_LOG = r'refused: stale command refused: {what} stamped (\d+\.\d\d) s before it arrived'


def test_commands_sent_straight_to_the_drivers_during_a_partition_are_refused_as_stale_after_it(
        split: Split) -> None:
    # During a 6 s partition (shorter than the DDS lease, so the participants stay matched and
    # their reliable writers resend) the supervisor side sends a cable target and a set_pressure
    # call straight to the drivers. When the link is back DDS delivers them; the drivers must
    # refuse them by their stamps, and the device state must show they were never applied.
    rig_watch, rig_rows_path = split.watch(split.rig, 45.0, 'rig-stale')
    sender = subprocess.Popen(
        [*split.supervisor.exec_prefix(), sys.executable, str(CLIENT), 'stale',
         str(STALE_SETPOINT_PA), str(STALE_TRAVEL_M)], env=split.env(split.supervisor),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = _Lines(sender)
    patterns = {'vacuum_regulator': _STALE_LOG.format(what='set_pressure'),
                'turnbuckles': _STALE_LOG.format(what="cable_target for 'left'")}
    try:
        ready = out.next_json(90.0)
        assert ready['ready'], ready
        assert harness.wait_until(lambda: rig_rows_path.exists()
                                  and 'heartbeat' in rig_rows_path.read_text(), 20.0)
        down = time.monotonic()
        split.rig.set_link(False)
        time.sleep(0.3)
        out.say('send')
        sent = out.next_json(10.0)['t']
        time.sleep(max(0.0, 6.0 - (time.monotonic() - down)))
        split.rig.set_link(True)
        up = time.monotonic()

        def refused() -> bool:
            logs = split.driver_logs()
            return all(re.search(p, logs[n]) for n, p in patterns.items())

        arrived = harness.wait_until(refused, 30.0, interval=0.2)
        refused_s = time.monotonic() - up
        time.sleep(2.0)  # a late application would show in the device state by now
        out.say('done')
        reply = out.next_json(20.0)
    finally:
        if sender.poll() is None:
            sender.kill()
        sender.wait(timeout=10.0)
        rig_watch.terminate()
        rig_watch.wait(timeout=20.0)
    logs = split.driver_logs()
    assert arrived, {n: re.findall(r'refused: .*', logs[n])[-3:] for n in patterns}
    ages = {n: float(match.group(1)) for n, p in patterns.items()
            if (match := re.search(p, logs[n])) is not None}
    rows = [json.loads(line) for line in rig_rows_path.read_text().splitlines()]
    after = [r for r in rows if r['t'] >= down]
    setpoints = [r['setpoint_pa'] for r in after if r['topic'] == 'vacuum_regulator/state']
    left = [r for r in after if r['topic'] == 'cable_state' and r['finger'] == 'left']
    stale_counts = {n: logs[n].count('refused: stale command refused') for n in DRIVER_NODES}
    print(f'\nstale commands: sent {sent - down:.2f} s into a 6.0 s partition; both refused '
          f'{refused_s:.2f} s after the link came back, at ages ' + ', '.join(
              f'{n} {a:.2f} s' for n, a in ages.items()) + f'; the sender got {reply["response"]}'
          f"; stale refusals per driver (the mode manager's own sends included): {stale_counts}"
          f'; vacuum setpoints read back after the partition began: {min(setpoints):.0f}..'
          f'{max(setpoints):.0f} Pa in {len(setpoints)} readings; left cable: axis states '
          f'{sorted({r["axis_state"] for r in left})}, travel up to '
          f'{max(r["travel_m"] for r in left) * 1000:.2f} mm in {len(left)} readings')
    for name, age in ages.items():
        # Stamped when sent, delivered once the link was back: at least that long on the way.
        assert age >= up - sent - 0.2, (name, age, up - sent)
    if reply['response'] is not None:  # the refusal travels back to the sender too
        assert not reply['response']['accepted']
        assert reply['response']['message'].startswith('stale command refused: set_pressure')
    # Device state, read back from the devices on the rig side: neither command was applied.
    assert setpoints and left, (len(setpoints), len(left))
    assert all(abs(s) < 1_000.0 for s in setpoints), (min(setpoints), max(setpoints))
    assert all(r['axis_state'] != 8 for r in left)  # never armed (8: CLOSED_LOOP_CONTROL)
    assert all(abs(r['travel_m']) < 0.001 and abs(r['target_travel_m'] - STALE_TRAVEL_M) > 0.005
               for r in left)


RECORDED = '/vacuum_regulator/state'  # one publisher (the rig's regulator node), 20 Hz polls
POLL_HZ = 20.0                        # poll_rate_hz of vacuum_regulator in config/rig_sim.yaml
WRITER_HISTORY = 10                   # the regulator's state publisher: reliable, keep last 10


def test_a_recording_across_a_partition_shows_the_gap_and_counts_what_never_arrived(
        split: Split) -> None:
    from jamming_control.bag.reader import BagReader
    from rclpy.serialization import deserialize_message

    from jamming_interfaces.msg import LineState

    # The supervisor's recorder records a rig topic; the link goes down for 6 s. The rig's
    # writer keeps its last 10 messages and resends them once the link is back; the rest never
    # arrive. The bag must show the gap and the stop message count the missing ones.
    recorder = harness.start_executable(
        'jamming_control', 'recorder',
        ['--ros-args', '-r', '__node:=gap_recorder', '-p', 'autostart:=true',
         '-p', f'output_root:={split.base}', '-p', 'bag_name:=gap',
         '-p', f"topics:=['{RECORDED}']"],
        split.base / 'logs', name='gap_recorder', env=harness.netns_env(split.supervisor,
                                                                        split.rig),
        prefix=split.supervisor.exec_prefix())
    seen_path = split.base / 'rig-stamps.jsonl'
    counter = None
    try:
        assert harness.wait_until(lambda: f'recording {RECORDED}' in recorder.log(), 30.0,
                                  interval=0.2), recorder.tail(30)
        counter = subprocess.Popen(
            [*split.rig.exec_prefix(), sys.executable, str(CLIENT), 'stamps', RECORDED, '40',
             str(seen_path)], env=split.env(split.rig), stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT)
        assert harness.wait_until(lambda: seen_path.exists()
                                  and len(seen_path.read_text().splitlines()) > 40, 30.0)
        split.rig.set_link(False)
        time.sleep(6.0)
        split.rig.set_link(True)
        time.sleep(6.0)  # data flows again; the resent history has arrived
        stop = split.client(split.supervisor, 'trigger', '/gap_recorder/stop')
    finally:
        if counter is not None:
            counter.terminate()
            counter.wait(timeout=20.0)
        recorder.stop(timeout=20.0)
    reader = BagReader(split.base / 'gap')
    reader.open()
    try:
        recorded = list(reader.messages([RECORDED]))
    finally:
        reader.close()
    stamps = [deserialize_message(m.data, LineState).header.stamp for m in recorded]
    bag_ns = [s.sec * 1_000_000_000 + s.nanosec for s in stamps]
    published = {json.loads(line)['stamp_ns'] for line in seen_path.read_text().splitlines()}
    # What the rig published while the bag recorded (seen on the rig side) and the bag lacks.
    missing = sorted(ns for ns in published - set(bag_ns) if bag_ns[0] <= ns <= bag_ns[-1])
    match = re.search(re.escape(RECORDED) + r': (\d+)', stop['message'])
    counted = int(match.group(1)) if match else 0
    log_gap = max(b.log_time_ns - a.log_time_ns for a, b in itertools.pairwise(recorded)) / 1e9
    stamp_gap = max(b - a for a, b in itertools.pairwise(sorted(bag_ns))) / 1e9
    print(f'\nrecording across a 6.0 s partition: {len(recorded)} messages of {RECORDED} in the '
          f'bag; the rig published {len(missing)} more in that time that never arrived; the '
          f'recorder counted {counted} ("{stop["message"]}"); the largest gap in the bag: '
          f'{log_gap:.2f} s by receive time, {stamp_gap:.2f} s by publisher stamp')
    assert stop['success'], stop
    assert counted == len(missing), (counted, len(missing))
    # Independently: 6 s at the 20 Hz poll, less the 10 messages the writer kept and resent.
    expected = 6.0 * POLL_HZ - WRITER_HISTORY
    assert abs(counted - expected) <= 0.2 * expected, (counted, expected)
    assert 5.0 <= log_gap <= 9.0
    assert stamp_gap >= 6.0 - WRITER_HISTORY / POLL_HZ - 1.0
