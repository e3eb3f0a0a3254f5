"""Hand-written calibrations and sim rigs for the tests of the calibration in the stack."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from jamming_control.characterize.calibration import (
    Calibration,
    calibration_from_results,
    parse_calibration,
)
from jamming_control.characterize.engine import run
from jamming_control.characterize.protocol import default_protocol
from jamming_control.characterize.sim_port import SimRigPort, finger_lines_description
from jamming_sim.rig.rig import Rig
from jamming_sim.rig_description import RigDescription, load_rig_description

ROOT = Path(__file__).resolve().parents[1]
RIG_YAML = ROOT / 'config' / 'rig_sim.yaml'
FINGER_LINES = ('finger_left', 'finger_right')


def sim_rig() -> RigDescription:
    """The packaged sim rig description."""
    return load_rig_description(RIG_YAML)


def line_entry(rig: RigDescription, line: str, fill_s: float, exhaust_s: float,
               dead_s: float = 0.05, offset_pa: float = 0.0, sigma_s: float = 0.0,
               leak_pa_s: float = 4.0, leak_ratio: float | None = 0.0) -> dict[str, Any]:
    """One ``lines.<line>`` entry of a calibration file."""
    kind = rig.lines[line].kind.name.lower()
    return {'kind': kind, 'fill_time_constant_s': fill_s, 'fill_time_constant_sigma_s': sigma_s,
            'exhaust_time_constant_s': exhaust_s, 'exhaust_time_constant_sigma_s': sigma_s,
            'dead_time_s': dead_s, 'regulator_offset_pa': offset_pa,
            'leak_test_pressure_pa': -85_000.0 if kind == 'vacuum' else 24_000.0,
            'leak_rate_pa_s': leak_pa_s, 'leak_resolved': True,
            'leak_time_constant_s': 85_000.0 / leak_pa_s if leak_pa_s > 0 else None,
            'leak_to_inlet_conductance': leak_ratio}


def finger_entry(mu: float, slack_m: float = 0.0) -> dict[str, Any]:
    """One ``fingers.<finger>`` entry of a calibration file."""
    return {'cable_slack_m': slack_m, 'cable_slack_sigma_m': 1e-5,
            'cable_stiffness_n_m': 5000.0, 'cable_stiffness_sigma_n_m': 10.0,
            'friction_coefficient': mu, 'friction_coefficient_sigma': 0.01,
            'bending_stiffness_nm2': [{'vacuum_pa': 0.0, 'value': 0.004}]}


def calibration(rig: RigDescription, lines: dict[str, dict[str, Any]],
                fingers: dict[str, dict[str, Any]] | None = None) -> Calibration:
    """A validated calibration of ``rig`` from hand-written entries."""
    data = {'calibration_version': 1, 'rig': rig.name, 'created_utc': '2026-12-22T00:00:00+00:00',
            'lines': lines, 'fingers': fingers or {}}
    return parse_calibration(data, rig, '<test calibration>')


def rig_with_finger_lines(volume_scale: float, inlet_m3_s: float,
                          slack_m: float = 0.002, mu: float = 0.8) -> RigDescription:
    """The sim rig whose finger lines' true volume and inlet differ from nominal (0.67 s)."""
    return finger_lines_description(RIG_YAML, volume_scale, inlet_m3_s, slack_m, mu)


def characterized(desc: RigDescription) -> Calibration:
    """Run the characterization of the finger lines and fingers on the pure sim of ``desc``."""
    results = run(SimRigPort(Rig(desc, rate_hz=100.0)), desc,
                  default_protocol(desc, lines=list(FINGER_LINES), fingers=list(desc.fingers)))
    data = yaml.safe_load(yaml.safe_dump(calibration_from_results(results)))
    return parse_calibration(data, desc, '<characterized>')
