"""rig.launch.py starts the drivers when sim_rig says its devices exist: both sides agree."""

from __future__ import annotations

import ast
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.ros


def launch_constant(name: str) -> str:
    tree = ast.parse((ROOT / 'src/jamming_control/launch/rig.launch.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == name for t in node.targets):
            assert isinstance(node.value, ast.Constant)
            return str(node.value.value)
    raise AssertionError(f'{name} is not defined in rig.launch.py')


def test_sim_rig_prints_the_line_the_launch_file_waits_for_once_its_devices_exist(
        tmp_path: Path, ros_run: Callable[..., Any], ros_probe: Any) -> None:
    ready = launch_constant('SIM_READY')
    run_dir = tmp_path / 'run'
    process = ros_run('jamming_sim', 'sim_rig', '--ros-args', '-p',
                      f'rig_description:={ROOT / "config/rig_sim.yaml"}',
                      '-p', f'run_dir:={run_dir}', name='sim_rig')
    assert ros_probe.wait_until(lambda: ready in process.log() or not process.alive(), 30.0)
    assert ready in process.log(), process.tail()
    # When the line is printed the devices are there to be opened.
    assert sorted(p.name for p in run_dir.iterdir()) == [
        'can_slcan', 'pressure_regulator', 'vacuum_regulator', 'valve_board']
