"""The whole simulated stack with a calibration: the mode manager's parameter and leak watch.

The calibration is measured first on the pure sim of ``config/rig_sim.yaml`` (the real
protocol, :mod:`jamming_control.characterize.sim_port`) and given to ``jamming up
--calibration``. Then, through ROS only: the mode manager's ``calibration`` parameter is that
file and read-only; the fingers are jammed and held; ``/diagnostics`` shows each finger line's
leak OK for a 10-minute hold (``JAMMING_QUIET_HOLD_S``, default 600 s) with its calibrated
baseline, never a warning; a leak opened on ``finger_left`` with
``sim/inject_fault`` (time constant 20 s: ``G = V / 20``, V from the rig description's ``sim:``
section) is flagged WARN within the stated time, its rate within 20 % of ``G |p| / V`` at the
chamber pressure the sim's ground truth reports.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from system_stack import CONFIG, SystemStack, session_args

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.system]

#: The hold without a leak that must raise no alarm, s (the issue: 10 minutes).
QUIET_HOLD_S = float(os.environ.get('JAMMING_QUIET_HOLD_S', '600'))

#: WARN within this long of the leak opening (one 3 s estimator window plus a 10 Hz report).
FLAGGED_WITHIN_S = 5.0


def _calibration_file(base: Path) -> Path:
    from jamming_control.characterize.calibration import calibration_from_results, dump_calibration
    from jamming_control.characterize.engine import run
    from jamming_control.characterize.protocol import default_protocol
    from jamming_control.characterize.sim_port import SimRigPort
    from jamming_sim.rig.rig import Rig
    from jamming_sim.rig_description import load_rig_description

    desc = load_rig_description(CONFIG)
    results = run(SimRigPort(Rig(desc, rate_hz=100.0)), desc,
                  default_protocol(desc, lines=['finger_left', 'finger_right'], fingers=[]))
    path = base / 'calibration.yaml'
    path.write_text(dump_calibration(calibration_from_results(results)), encoding='utf-8')
    return path


def _leak_status(stack: SystemStack, line: str, timeout: float,
                 want: Any = None) -> dict[str, str]:
    """The newest ``mode_manager: leak <line>`` status values (plus level, message)."""
    deadline = time.monotonic() + timeout
    seen: dict[str, str] = {}
    while time.monotonic() < deadline:
        for _, array in reversed(list(stack.diagnostics.history)):
            for status in array.status:
                if status.name.endswith(f': leak {line}'):
                    seen = {kv.key: kv.value for kv in status.values}
                    seen['level'] = str(int.from_bytes(status.level, 'little')
                                        if isinstance(status.level, bytes) else status.level)
                    seen['message'] = status.message
                    break
            if seen:
                break
        if seen and (want is None or want(seen)):
            return seen
        time.sleep(0.1)
    raise AssertionError(f'no matching leak status of {line} within {timeout} s; last {seen}')


@pytest.mark.timeout(QUIET_HOLD_S + 400.0)
def test_a_calibrated_stack_watches_held_lines_and_flags_a_leak_opened_mid_hold(
        tmp_path: Path) -> None:
    from jamming_control.cli import up
    from jamming_control.cli.ros_client import RosClient
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    from jamming_interfaces.srv import InjectFault

    calibration = _calibration_file(tmp_path)
    args = session_args(tmp_path, record=False)
    args.calibration = str(calibration)
    with up.Session(args) as session:
        ros = RosClient('system_test_calibration')
        try:
            stack = SystemStack(session, ros, tmp_path)
            stack.wait_mode('SOFT', 30.0, since=0.0)
            got = stack.call(GetParameters, 'mode_manager/get_parameters',
                             GetParameters.Request(names=['calibration']))
            assert got.values[0].string_value == str(calibration)
            blank = Parameter(name='calibration', value=ParameterValue(
                type=ParameterType.PARAMETER_STRING, string_value=''))
            refused = stack.call(SetParameters, 'mode_manager/set_parameters',
                                 SetParameters.Request(parameters=[blank]))
            assert not refused.results[0].successful  # read-only

            _, result, _ = stack.pinch()  # the finger lines hold their vacuum in GRASP_HOLD
            assert result.success, result.message
            stack.wait_mode('GRASP_HOLD', 10.0)
            hold_end = time.monotonic() + QUIET_HOLD_S
            checks = 0
            while time.monotonic() < hold_end:  # a long hold without a leak: never a warning
                left = _leak_status(stack, 'finger_left', 10.0)
                assert left['level'] == '0', left
                assert left['calibrated_baseline'].endswith('kPa'), left
                for line in ('finger_right',):
                    assert _leak_status(stack, line, 10.0)['level'] == '0'
                assert stack.mode() == 'GRASP_HOLD'
                checks += 1
                time.sleep(1.0)
            print(f'\nno leak alarm in a {QUIET_HOLD_S:.0f} s hold ({checks} checks of both '
                  'finger lines)')
            volume = yaml.safe_load(CONFIG.read_text())['sim']['pneumatics']['lines'][
                'finger_left']['volume_m3']
            response = stack.call(InjectFault, 'sim/inject_fault', InjectFault.Request(
                target='finger_left', fault='leak', value=volume / 20.0))
            assert response.accepted, response.message
            opened = time.monotonic()
            warned = _leak_status(stack, 'finger_left', 20.0, lambda s: s['level'] == '1')
            assert time.monotonic() - opened <= FLAGGED_WITHIN_S
            time.sleep(3.5)  # a whole window after the leak opened
            settled = _leak_status(stack, 'finger_left', 5.0, lambda s: s['level'] == '1')
            truth = stack.truth.latest()
            absolute = truth.chamber_pressures_pa[list(truth.line_names).index('finger_left')]
            gauge = absolute - truth.ambient_pressure_pa
            g_total = volume / 20.0 + yaml.safe_load(CONFIG.read_text())['sim']['pneumatics'][
                'lines']['finger_left']['leak_conductance_m3_s']
            true_rate = abs(gauge) * g_total / volume
            assert float(settled['leak_rate_pa_s']) == pytest.approx(true_rate, rel=0.20)
            assert warned['cause'] == 'leak'
            assert math.isinf(float(settled['time_to_lose_hold_s']))
            assert stack.mode() == 'GRASP_HOLD'  # the regulator feeds it: a warning, no fault
        finally:
            ros.close()
