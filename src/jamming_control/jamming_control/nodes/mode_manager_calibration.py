"""The mode manager's calibration: its parameters, the calibrated rig, the leak diagnostics.

Called by :class:`~.mode_manager_node.ModeManagerNode` (three hooks):

- :func:`setup_calibration` once at start, right after the rig description is loaded: declares
  the read-only parameters ``calibration`` (path of a ``calibration.yaml`` from ``jamming
  characterize``; empty = nominal values), ``leak_warn_factor``, ``leak_fault_horizon_s`` and
  ``leak_window_s``; loads and validates the calibration against the rig (another rig's file,
  unknown names, non-finite or out-of-range values refuse to start, naming the file and key)
  and returns the :class:`~jamming_control.modes.calibrated_timing.CalibratedRig` the node uses
  everywhere (behaviours, fault monitor, model view) and the
  :class:`~jamming_control.modes.behaviours.monitor.LeakSettings` of its fault monitor;
- :func:`regulator_readings` every tick: each line's regulator reading (its own sensor) from the
  newest ``<regulator>/state`` message, for the monitor to tell a leak from a regulator that
  stopped;
- :func:`leak_diagnostics` with every ``/diagnostics`` publication: one status per line with a
  chamber sensor: its leak rate while it holds, the calibrated baseline, the predicted time to
  lose the hold, the cause; WARN over ``leak_warn_factor`` x baseline, ERROR when the hold is
  lost within ``leak_fault_horizon_s``.

Thread-safety: as the node's (called from its constructor and its control loop).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from jamming_sim.rig_description import RigDescription

from jamming_control.characterize.calibration import load_calibration
from jamming_control.characterize.errors import CalibrationError
from jamming_control.characterize.leak import FAULT, WARN
from jamming_control.errors import ConfigError
from jamming_control.modes.behaviours.monitor import FaultMonitor, LeakSettings
from jamming_control.modes.calibrated_timing import with_calibration

__all__ = ['leak_diagnostics', 'regulator_readings', 'setup_calibration']

_LEVEL = {WARN: DiagnosticStatus.WARN, FAULT: DiagnosticStatus.ERROR}


def setup_calibration(node: Any, params: Any,
                      rig: RigDescription) -> tuple[RigDescription, LeakSettings]:
    """Declare the calibration parameters; return (the rig to use, the leak settings).

    ``params`` is the node's :class:`~jamming_control.nodes.params.Params`.
    :raises ConfigError: the calibration cannot be read or is not of this rig (the message
        names the file and the key).
    """
    path = params.string('calibration', '', 'calibration.yaml of jamming characterize for this '
                         'rig (measured time constants, leak baselines, mu); empty: nominal '
                         'values; read at start only')
    leak = LeakSettings(
        warn_factor=params.floating(
            'leak_warn_factor', 3.0, 'a held line leaking faster than this many times its '
            'calibrated baseline warns on /diagnostics', 1.0, 1000.0),
        fault_horizon_s=params.floating(
            'leak_fault_horizon_s', 60.0, 'a leak that loses the grasp or the shape lock '
            'within this time faults to the safe state, s', 1.0, 3600.0),
        window_s=params.floating(
            'leak_window_s', 3.0, 'sliding window of the leak estimate (detection takes about '
            'one window), s', 0.5, 60.0))
    if not path:
        node.get_logger().info('calibration: none (nominal time constants and mu); leak '
                               'baselines unknown')
        return rig, leak
    try:
        calibration = load_calibration(path, rig)
    except CalibrationError as error:
        raise ConfigError(f"parameter 'calibration': {error}") from error
    calibrated = with_calibration(rig, calibration, path)
    mus = ', '.join(f'{name} {calibrated.nominal_mu[name]:.3f} -> '
                    f'{cal.friction_coefficient:.3f}'
                    for name, cal in calibration.fingers.items())
    taus = ', '.join(f'{name} {cal.fill_time_constant_s:.3f}/{cal.exhaust_time_constant_s:.3f} s'
                     for name, cal in calibration.lines.items())
    node.get_logger().info(f'calibration {path} ({calibration.created_utc}): lines (fill/'
                           f'exhaust) {taus or "none"}; mu {mus or "nominal"}')
    return calibrated, leak


def regulator_readings(regulator_state: Mapping[str, Any],
                       rig: RigDescription) -> dict[str, float]:
    """Line -> its regulator's own reading (gauge Pa) from the newest state messages.

    ``regulator_state`` is ``DriverTopics.regulator_state`` (regulator -> slot with ``msg``).
    A regulator without a valid reading gives NaN.
    """
    out: dict[str, float] = {}
    for line, spec in rig.lines.items():
        slot = regulator_state.get(spec.regulator)
        msg = None if slot is None else slot.msg
        if msg is None or not msg.valid or not math.isfinite(msg.measured_pa):
            out[line] = math.nan
        else:
            out[line] = float(msg.measured_pa)
    return out


def leak_diagnostics(node_name: str, monitor: FaultMonitor,
                     rig: RigDescription) -> list[DiagnosticStatus]:
    """One ``/diagnostics`` status per line with a chamber sensor (see the module docstring)."""
    statuses = []
    for line, spec in rig.lines.items():
        if spec.sensor is None:
            continue
        rate, at = monitor.leak_baseline(line)
        baseline = (f'{rate:.3g} Pa/s at {at / 1000.0:.1f} kPa' if at else
                    'unknown (no calibration)')
        status = DiagnosticStatus(name=f'{node_name}: leak {line}', hardware_id=line)
        got = monitor.leaks.get(line)
        values = [KeyValue(key='calibrated_baseline', value=baseline)]
        if got is None:
            status.level = DiagnosticStatus.OK
            status.message = 'not holding'
        else:
            status.level = _LEVEL.get(got.level, DiagnosticStatus.OK)
            status.message = got.message
            values += [KeyValue(key='leak_rate_pa_s', value=f'{got.rate_pa_s:.4g}'),
                       KeyValue(key='baseline_here_pa_s', value=f'{got.baseline_pa_s:.4g}'),
                       KeyValue(key='time_to_lose_hold_s', value=f'{got.time_to_lose_s:.4g}'),
                       KeyValue(key='cause', value=got.cause),
                       KeyValue(key='resolved', value=str(got.resolved).lower())]
        status.values = values
        statuses.append(status)
    return statuses
