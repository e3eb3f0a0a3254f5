"""``jamming characterize --sim`` end to end: sim_rig, drivers, mode manager, the CLI's ROS port.

One run of the real command on a rig description whose hidden ``sim:`` values differ from
nominal (one line and one finger, to keep it short); the calibration it writes is then checked
against the sim's truth, read only after the run: chamber time constants V / (G_in + G_leak) and
V / (G_ex + G_leak) and the leak's V / G_leak, the finger's cable slack, cable stiffness and mu,
from the description's ``sim:`` section. The finger sweeps go through the turnbuckle node's
``move_cable`` action and the drives' ``cable_states`` over the SLCAN link, each point read once
the drive settled (:mod:`jamming_control.characterize.settle`). Needs the built workspace;
about two and a half minutes.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[3]
CONFIG = ROOT / 'config' / 'rig_sim.yaml'
VOLUME, G_IN, G_EX, G_LEAK = 2.0e-5, 4.0e-5, 6.5e-5, 2.0e-5 / 250.0
K_CABLE, SLACK, MU = 4200.0, 0.0012, 0.55


def _config(tmp_path: Path) -> Path:
    data: dict[str, Any] = yaml.safe_load(CONFIG.read_text(encoding='utf-8'))
    line = data['sim']['pneumatics']['lines']['finger_left']
    line.update(volume_m3=VOLUME, inlet_conductance_m3_s=G_IN, exhaust_conductance_m3_s=G_EX,
                leak_conductance_m3_s=G_LEAK)
    data['sim']['fingers'] = {'left': {'cable_stiffness_n_m': K_CABLE, 'cable_slack_m': SLACK,
                                       'friction_coefficient': MU}}
    path = tmp_path / 'rig_hidden.yaml'
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def test_jamming_characterize_sim_writes_a_calibration_that_matches_the_hidden_truth(
        tmp_path: Path) -> None:
    config = _config(tmp_path)
    out = tmp_path / 'out'
    cmd = [sys.executable, '-m', 'jamming_control.cli.main', 'characterize', '--sim',
           '--config', str(config), '--lines', 'finger_left', '--fingers', 'left',
           '--out', str(out), '--run-dir', str(tmp_path / 'run'),
           '--log-dir', str(tmp_path / 'logs')]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=290, check=False,
                          env=dict(os.environ), cwd=ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert 'lines: pump-down / fill step 1/3' in done.stdout  # progress printed
    assert (out / 'characterization.md').is_file()
    assert (out / 'line_finger_left.png').is_file()
    cal = yaml.safe_load((out / 'calibration.yaml').read_text(encoding='utf-8'))
    line = cal['lines']['finger_left']
    assert line['fill_time_constant_s'] == pytest.approx(VOLUME / (G_IN + G_LEAK), rel=0.05)
    assert line['exhaust_time_constant_s'] == pytest.approx(VOLUME / (G_EX + G_LEAK), rel=0.05)
    assert line['leak_resolved']
    assert line['leak_time_constant_s'] == pytest.approx(VOLUME / G_LEAK, rel=0.10)
    finger = cal['fingers']['left']
    assert finger['cable_slack_m'] == pytest.approx(SLACK, abs=0.1e-3)
    assert finger['cable_stiffness_n_m'] == pytest.approx(K_CABLE, rel=0.05)
    assert finger['friction_coefficient'] == pytest.approx(MU, rel=0.10)
    assert (out / 'finger_left.png').is_file()
    check = subprocess.run([sys.executable, '-m', 'jamming_control.cli.main', 'config', 'check',
                            str(config), '--calibration', str(out / 'calibration.yaml')],
                           capture_output=True, text=True, timeout=60, check=False, cwd=ROOT)
    assert check.returncode == 0, check.stdout + check.stderr
    assert 'is valid for it: 1 lines, 1 fingers' in check.stdout
