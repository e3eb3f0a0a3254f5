"""sim_rig's exit: it keeps its devices until no driver holds a port, so safe states land.

``ros2 launch`` Ctrl-C signals every process at the same instant; before, the simulator's ports
vanished first and the drivers logged "could not reach the safe state (process exit): ... port
lost". Also :func:`jamming_sim.shutdown.holders`, checked against fds this test opens itself.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from jamming_sim.shutdown import StopSignals, holders

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'
DEVICES = ['can_slcan', 'pressure_regulator', 'vacuum_regulator', 'valve_board']


def test_holders_names_the_processes_that_have_a_file_open_through_a_symlink(
        tmp_path: Path) -> None:
    target = tmp_path / 'device'
    target.write_text('')
    link = tmp_path / 'link'
    link.symlink_to(target)
    assert holders([str(link)]) == {}
    child = subprocess.Popen(  # another process holding the file
        [sys.executable, '-c', f'f = open({str(target)!r}); import sys; sys.stdin.read()'],
        stdin=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 10.0
        while str(link) not in holders([str(link)]) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert holders([str(link)]) == {str(link): [child.pid]}
        assert holders([str(link)], exclude=[child.pid]) == {}
    finally:
        child.communicate(b'', timeout=10.0)
    assert holders([str(link)]) == {}


def test_stop_signals_turn_sigint_and_sigterm_into_a_flag_and_count_them() -> None:
    # What was installed before (Python's default, or SIG_IGN when the run was started in the
    # background by a non-interactive shell) is what the context must put back.
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    woken: list[bool] = []
    with StopSignals(wake=lambda: woken.append(True)) as stop:
        assert not stop.requested and stop.cause == ''
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)  # the handler runs at the next bytecode boundary
        assert stop.requested and stop.cause == 'SIGTERM' and stop.count == 1
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)
        assert stop.count == 2 and stop.cause == 'SIGTERM'
    assert woken == [True, True]
    assert {sig: signal.getsignal(sig) for sig in before} == before


def start_sim(ros_run: Callable[..., Any], ros_probe: Any, run_dir: Path,
              *params: str) -> Any:
    args = ['--ros-args', '-p', f'rig_description:={CONFIG}', '-p', f'run_dir:={run_dir}']
    for param in params:
        args += ['-p', param]
    process = ros_run('jamming_sim', 'sim_rig', *args, name='sim_rig')
    ros_probe.wait_for_node('sim_rig', process=process)
    assert ros_probe.wait_until(lambda: 'devices ready' in process.log(), 15.0)
    return process


@pytest.mark.ros
def test_the_sim_keeps_its_devices_and_ground_truth_until_the_last_port_is_closed(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    from jamming_interfaces.msg import SimGroundTruth

    run_dir = tmp_path / 'run'
    process = start_sim(ros_run, ros_probe, run_dir)
    truths = ros_probe.collect(SimGroundTruth, '/sim/ground_truth')
    port = os.open(run_dir / 'valve_board', os.O_RDWR | os.O_NOCTTY)
    try:
        process.signal(signal.SIGINT)
        assert ros_probe.wait_until(lambda: 'waiting up to 8.0 s' in process.log(), 5.0)
        assert ('SIGINT: waiting up to 8.0 s for the drivers to close valve_board before '
                'removing the devices') in process.log()
        before = len(truths)
        ros_probe.spin(1.0)
        assert process.alive()
        assert sorted(p.name for p in run_dir.iterdir()) == DEVICES
        assert len(truths) > before + 10  # still stepping and publishing (20 Hz)
    finally:
        os.close(port)
    closed = time.monotonic()
    assert ros_probe.wait_until(lambda: not process.alive(), 5.0), process.log()
    assert time.monotonic() - closed < 2.0
    assert process.process.returncode == 0
    assert list(run_dir.iterdir()) == []
    log = process.log()
    assert 'SIGINT: every device port closed after' in log
    assert 'Traceback' not in log and 'Failed to publish' not in log


@pytest.mark.ros
def test_a_port_never_closed_delays_the_exit_by_shutdown_wait_s_and_is_named(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    run_dir = tmp_path / 'run'
    process = start_sim(ros_run, ros_probe, run_dir, 'shutdown_wait_s:=1.0')
    port = os.open(run_dir / 'vacuum_regulator', os.O_RDWR | os.O_NOCTTY)
    try:
        signalled = time.monotonic()
        process.signal(signal.SIGTERM)
        assert ros_probe.wait_until(lambda: not process.alive(), 6.0), process.log()
        assert 0.9 < time.monotonic() - signalled < 4.0
    finally:
        os.close(port)
    assert (f'removing the devices while still open: vacuum_regulator by pid {os.getpid()}'
            in process.log())


@pytest.mark.ros
def test_a_driver_signalled_with_the_sim_reaches_its_safe_state_on_the_live_device(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    run_dir = tmp_path / 'run'
    sim = start_sim(ros_run, ros_probe, run_dir)
    reg = ros_run('jamming_control', 'regulator_node', '--ros-args',
                  '-r', '__node:=vacuum_regulator', '-p', f'port:={run_dir / "vacuum_regulator"}',
                  '-p', 'unit_id:=A', '-p', 'device_units:=PSIG', '-p', 'autostart:=true',
                  '-p', 'range_min_pa:=-100000.0', '-p', 'range_max_pa:=0.0',
                  name='vacuum_regulator')
    assert ros_probe.wait_until(lambda: 'activating from a known state' in reg.log(), 15.0)
    # What a terminal's Ctrl-C does to launch's process group: both at the same instant.
    sim.signal(signal.SIGINT)
    reg.signal(signal.SIGINT)
    assert ros_probe.wait_until(lambda: not sim.alive() and not reg.alive(), 10.0)
    assert 'process exit: safe state: setpoint 0 Pa gauge' in reg.log()
    assert 'could not reach the safe state' not in reg.log()
    assert 'every device port closed after' in sim.log()
