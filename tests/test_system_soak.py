"""Soak: the whole simulated stack runs pinch / release / wrap / release cycles and does not wear.

One ``jamming up --sim --record`` session (sim_rig, both regulator nodes, the valve node, the
turnbuckle node, the mode manager and the recorder, each its own process started as ``ros2 run``
would) runs ``JAMMING_SOAK_CYCLES`` cycles of the paper's two grasps: the 25 mm ball pinched with
jammed fingers, released, the 200 mm ball wrapped with soft fingers, released. After every cycle
each node's open file descriptors (``/proc/<pid>/fd``) and resident set size (``VmRSS``) are
sampled.

Pass criteria (independent of the code under test):

- every goal succeeds; after each grasp the sim's ground truth holds the ball against its weight
  plus the configured perturbation (m g + 0.5 N = 0.598 N); after each release the mode is SOFT
  and every chamber is within 2 kPa of ambient (ground truth);
- between the mean of the first and of the last tenth of the cycles no node gains more than
  ``FD_GROWTH_MAX`` descriptors or more than ``RSS_GROWTH_MAX_KIB`` KiB or ``RSS_GROWTH_MAX_FRAC``
  of its starting RSS, whichever is larger (a one-descriptor-per-cycle leak fails from 4 cycles
  on; a 100 KiB-per-cycle leak fails from about 60 cycles on);
- after the session no node process and no process of a node's process group is left.
- the recorder (recording every topic the whole time) reports no drop: no middleware
  message-lost event, no gap in a publisher's sequence numbers, no failed write; every rig topic
  is in the bag, and the bag, read back with mcap's own reader, holds exactly the messages the
  recorder counted. With 100 cycles (~15 minutes) this is the rig's real load for >10 minutes.

Time base: the sim runs at ``real_time_factor`` 1 (the default). Its serial devices and ODrive
axis dynamics run in wall-clock time whatever the factor, while pneumatics and mechanics run in
sim time, and the mode manager's timeouts are wall-clock: a faster factor would change the ratio
of pump-down to cable time the behaviours see, so it is not a faithful rig. A cycle takes about
9 s on the 2-core development machine (pinch 4.3 s, wrap 1.2 s, releases 1.5 s each, plus
the object swaps), so 100 cycles take about 15 minutes: the default of 45 cycles fits in about
8 minutes with bring-up and teardown (``JAMMING_SOAK_CYCLES=100`` runs the full soak).

Run: ``pytest tests/test_system_soak.py -m slow -s`` (``-s`` shows the figures).
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from system_stack import (
    BALL_MASS_KG,
    NEAR_AMBIENT_PA,
    PERTURBATION_N,
    PINCH_BALL,
    STATUS_SUCCEEDED,
    WRAP_BALL,
    G,
    SystemStack,
    open_fds,
    process_group_alive,
    rss_kib,
    system_stack,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.system]

DEFAULT_CYCLES = 45
CYCLES = int(os.environ.get('JAMMING_SOAK_CYCLES', str(DEFAULT_CYCLES)))
CYCLE_BUDGET_S = 30.0  # the pytest timeout allows this much per cycle (a cycle takes ~9 s)
FD_GROWTH_MAX = 2
RSS_GROWTH_MAX_KIB = 4096
RSS_GROWTH_MAX_FRAC = 0.05
# Topics of every node at their configured rates (the bag must hold them all).
RIG_TOPICS = ('/grasper_state', '/jamming/heartbeat', '/vacuum_regulator/state',
              '/pressure_regulator/state', '/valves/state', '/turnbuckles/cable_states',
              '/sim/ground_truth', '/diagnostics')
NEEDED_N = BALL_MASS_KG * G + PERTURBATION_N  # 0.598 N


def _grasp_and_release(stack: SystemStack, label: str, cycle: int) -> tuple[float, float]:
    """One grasp of the ball in place and its release; (grasp s, release s)."""
    status, result, grasp_s = stack.pinch() if label == 'pinch' else stack.wrap()
    assert status == STATUS_SUCCEEDED, f'cycle {cycle}: {label} failed: {result.message}'
    held, force = stack.held()
    assert held and force > NEEDED_N, (f'cycle {cycle}: after the {label} the ground truth '
                                       f'holds {force:.3f} N (needs {NEEDED_N:.3f} N)')
    status, result, release_s = stack.release()
    assert status == STATUS_SUCCEEDED, f'cycle {cycle}: release after {label}: {result.message}'
    mode = stack.mode()
    assert mode == 'SOFT', f'cycle {cycle}: mode {mode} after the release'
    gauge = stack.gauge(stack.truth.fresh())
    assert all(abs(p) <= NEAR_AMBIENT_PA for p in gauge.values()), (
        f'cycle {cycle}: chambers not vented after the release: {gauge}')
    return grasp_s, release_s


def _bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic in every ``.mcap`` file of ``bag``, read with mcap's own reader."""
    counts: dict[str, int] = {}
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            for _schema, channel, _message in make_reader(stream).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def _check_recording(status: dict[str, Any], duration: float) -> list[str]:
    """The recorder's final status against the bag on disk: no drop, every message in the file.

    The recorder counts drops from the middleware (message-lost events, gaps in the publishers'
    sequence numbers) and failed writes; the bag is read back independently with mcap's reader.
    """
    topics: dict[str, dict[str, Any]] = status['topics']
    counts = _bag_counts(Path(status['bag']))
    print(f'  recording: {status["messages"]} messages on {len(topics)} topics over '
          f'{status["elapsed_s"]:.0f} s ({duration:.0f} s of cycles), drops {status["drops"]}; '
          f'bag {status["bag"]}')
    for name in RIG_TOPICS:
        if name in topics:
            rate = topics[name]['messages'] / status['elapsed_s']
            print(f'    {name:<28} {topics[name]["messages"]:>8} messages, {rate:6.1f} /s')
    problems = []
    if status['drops'] != 0:
        lossy = {name: t['lost'] for name, t in topics.items() if t['lost']}
        problems.append(f'the recorder dropped {status["drops"]} messages: {lossy}')
    mismatched = {name: (t['messages'], counts.get(name, 0)) for name, t in topics.items()
                  if counts.get(name, 0) != t['messages']}
    if mismatched:
        problems.append(f'bag counts differ from the recorder status (status, file): {mismatched}')
    missing = [name for name in RIG_TOPICS if name not in topics]
    if missing:
        problems.append(f'rig topics not recorded: {missing}')
    return problems


def _window_mean(samples: list[dict[str, tuple[int, int]]], name: str, index: int,
                 first: bool) -> float:
    tenth = max(1, len(samples) // 10)
    window = samples[:tenth] if first else samples[-tenth:]
    return statistics.fmean(sample[name][index] for sample in window)


@pytest.mark.timeout(int(120 + CYCLES * CYCLE_BUDGET_S))
def test_pinch_and_wrap_cycles_all_succeed_and_no_node_gains_descriptors_or_memory(
        tmp_path: Path) -> None:
    assert CYCLES >= 1, f'JAMMING_SOAK_CYCLES must be >= 1, got {CYCLES}'
    samples: list[dict[str, tuple[int, int]]] = []
    timings: dict[str, list[float]] = {'pinch': [], 'wrap': [], 'release': []}
    t0 = time.monotonic()
    with system_stack(tmp_path, record=True) as stack:
        pids = stack.node_pids()
        assert set(pids) == {'sim_rig', 'vacuum_regulator', 'pressure_regulator', 'valves',
                             'turnbuckles', 'mode_manager', 'recorder'}, pids
        samples.append({name: (open_fds(pid), rss_kib(pid)) for name, pid in pids.items()})
        started = time.monotonic()
        for cycle in range(1, CYCLES + 1):
            for label, ball in (('pinch', PINCH_BALL), ('wrap', WRAP_BALL)):
                stack.set_object(*ball)
                grasp_s, release_s = _grasp_and_release(stack, label, cycle)
                timings[label].append(grasp_s)
                timings['release'].append(release_s)
            dead = [name for name, pid in pids.items() if not os.path.exists(f'/proc/{pid}')]
            assert not dead, f'cycle {cycle}: node processes gone: {dead}'
            samples.append({name: (open_fds(pid), rss_kib(pid)) for name, pid in pids.items()})
            if cycle % max(1, CYCLES // 10) == 0 or cycle == CYCLES:
                print(f'  cycle {cycle}/{CYCLES}: {time.monotonic() - started:.0f} s', flush=True)
        duration = time.monotonic() - started
        recording = stack.stop_recording()
        pgids = dict(pids)  # every node is its own process group leader (start_new_session)
    # The session is closed: nothing of any node may be left.
    leftovers = [name for name, pgid in pgids.items() if process_group_alive(pgid)]

    cycle_samples = samples[1:]  # the bring-up sample is shown, the tenths are over cycles
    print(f'\nsoak: {CYCLES} cycles (pinch, release, wrap, release) in {duration:.0f} s '
          f'({duration / CYCLES:.1f} s per cycle; bring-up and teardown '
          f'{time.monotonic() - t0 - duration:.0f} s)')
    for label, values in timings.items():
        print(f'  {label:<8} median {statistics.median(values):5.2f} s, max {max(values):5.2f} s')
    print(f'  per node, mean of the first vs the last tenth of the cycles '
          f'({max(1, len(cycle_samples) // 10)} sample(s) each):')
    print(f'  {"node":<20} {"fd start":>8} {"fd end":>7} {"RSS start KiB":>14} '
          f'{"RSS end KiB":>12} {"growth KiB":>11}')
    problems: list[str] = []
    for name in pids:
        fd0 = _window_mean(cycle_samples, name, 0, True)
        fd1 = _window_mean(cycle_samples, name, 0, False)
        rss0 = _window_mean(cycle_samples, name, 1, True)
        rss1 = _window_mean(cycle_samples, name, 1, False)
        print(f'  {name:<20} {fd0:8.1f} {fd1:7.1f} {rss0:14.0f} {rss1:12.0f} '
              f'{rss1 - rss0:11.0f}   (at bring-up: {samples[0][name][0]} fds, '
              f'{samples[0][name][1]} KiB)')
        if fd1 - fd0 > FD_GROWTH_MAX:
            problems.append(f'{name}: {fd1 - fd0:.1f} more file descriptors')
        rss_bound = max(RSS_GROWTH_MAX_KIB, RSS_GROWTH_MAX_FRAC * rss0)
        if rss1 - rss0 > rss_bound:
            problems.append(f'{name}: RSS grew {rss1 - rss0:.0f} KiB (bound {rss_bound:.0f})')
    print(f'  leftover processes: {leftovers or "none"}')
    problems += _check_recording(recording, duration)
    assert not leftovers, f'node processes left after the session: {leftovers}'
    assert not problems, '; '.join(problems)
