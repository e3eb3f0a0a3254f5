"""Typed, validated rig description: the YAML file the simulated rig and the mode manager share.

:func:`load_rig_description` reads a file, :func:`parse_rig_description` a mapping already loaded.
Both return a frozen :class:`RigDescription` or raise :class:`~jamming_sim.errors.RigConfigError`
whose message names the file, the key path (``lines.finger_left.inlet_channel``) and what was
expected. Nothing is opened or created: ports and ``run_dir`` are only strings here.

Validation: types (a YAML boolean is not a number, an integer is accepted where a float is), finite
numbers (``.nan``/``.inf`` refused), ranges, unknown keys (typos never pass silently), duplicate
keys, cross-references (line -> regulator, finger -> line, shape lock -> lines, sim -> lines),
matching line/regulator kinds, relay channel collisions, CAN node id collisions, and behaviour
defaults against the regulator ranges and safety limits.

Units: SI throughout (Pa, N, m, s, N m, N m^2). Pressures are GAUGE, signed, negative = vacuum,
except ``ambient_pressure_pa`` (absolute). A device unit keeps its label (``device_units``).

Schema (every key required unless marked optional)::

    name: str                          # rig name
    ambient_pressure_pa: float         # absolute ambient pressure, Pa, in [50e3, 110e3]
    run_dir: str                       # optional; directory of the simulated device paths;
                                       #   relative ports/CAN channels resolve against it
    regulators:                        # at least one
      <name>:
        kind: vacuum | pressure
        port: str                      # serial port: absolute, URL with '://', or run_dir-relative
        baud: int                      # one of 9600 19200 38400 57600 115200
        unit_id: str                   # Alicat unit id, one letter A-Z
        device_units: str              # unit the device is configured in, e.g. PSIG, kPa, inHgV
        range_pa: [min, max]           # controllable gauge range, Pa; vacuum: within
                                       #   [-ambient, 0]; pressure: within [0, 1e6]; min < max
        poll_rate_hz: float            # (0, 200]
        command_timeout_s: float       # (0, 10]
    valve_board:
      model: str                       # a Numato board of jamming_control.devices.capabilities,
                                       #   e.g. numato_usb_relay_16 (16 relays, 5 analog inputs)
      port: str
      baud: int                        # nominal for USB CDC, any of the rates above
      channels: int                    # optional: relay channels; must be the model's count
      poll_rate_hz: float              # read-back sweep rate, (0, 100]
      command_timeout_s: float         # (0, 10]
    lines:                             # at least one
      <name>:
        kind: vacuum | pressure        # must match the regulator's kind
        regulator: <regulator name>
        inlet_channel: int             # relay channel, 0..channels-1, unique over the board
        exhaust_channel: int           # relay channel, 0..channels-1, unique over the board
        safe_state: PRESSURIZE | HOLD | VENT   # valve state taken on a fault
        sensor:                        # optional: the chamber's own pressure sensor
          adc_channel: int             # analog input of the valve board, unique; the board
                                       #   model must have it (an 8-relay board has none)
          range_pa: [min, max]         # gauge range of the ratiometric (10..90 %) sensor, Pa
    can:
      interface: socketcan | virtual | slcan
      channel: str                     # e.g. can0; for slcan a serial port
      bitrate: int                     # 125000 250000 500000 1000000
    fingers:                           # at least one
      <name>:
        node_id: int                   # ODrive CAN node id 0..63, unique
        line: <line name>              # its jamming line: kind vacuum, not shared
        travel_per_motor_rev_m: float  # cable travel per turnbuckle revolution, m, (0, 0.1]
        torque_to_tension_n_per_nm: float  # cable tension per motor torque, N/(N m), > 0
        travel_limits_m: [min, max]    # cable travel from home, m, min < max, |.| <= 1
        max_tension_n: float           # (0, 1000]
        home_travel_m: float           # within travel_limits_m
        max_speed_m_s: float           # (0, 1]
        fingertip_radius_m: float      # (0, 0.1]
        jamming: <structure>
        substrate_bending_stiffness_nm2: float  # optional, > 0; absent = the paper's choice,
                                       #   the geometric mean of jammed and unjammed stiffness
    shape_lock:
      pressure_line: <line name>       # kind pressure
      jamming_line: <line name>        # kind vacuum, no finger uses it
      actuator_length_m: float         # (0, 1]
      jamming: <structure>
    behaviour:                         # defaults of the goals (a 0 in a goal means "this value")
      jam_vacuum_pa, jam_tolerance_pa, jam_timeout_s, jammed_threshold_pa,
      vent_threshold_pa, vent_timeout_s, lock_actuator_pressure_pa, lock_vacuum_pa,
      lock_settle_time_s, lock_tolerance_pa, lock_timeout_s, pinch_target_tension_n,
      wrap_target_tension_n, grasp_max_travel_m, grasp_speed_m_s, grasp_timeout_s,
      tension_tolerance_n, tension_confirm_time_s, tension_confirm_travel_m,
      contact_torque_rise_nm, contact_stall_travel_m, contact_stall_time_s, hold_band_pa,
      release_speed_m_s, release_timeout_s, home_tolerance_m, stiffness_timeout_s
      (see :class:`BehaviourDefaults` for units and ranges)
    safety:
      vacuum_limit_pa: float           # most negative gauge setpoint allowed, [-ambient, 0)
      pressure_limit_pa: float         # largest positive gauge setpoint allowed, (0, 1e6]
      pressure_fault_margin_pa: float  # a reading this far beyond a limit is a fault, > 0
      tension_fault_margin_n: float    # tension above max_tension_n + margin is a fault, >= 0
      max_cable_speed_m_s: float       # (0, 1]
    watchdog:
      observation_timeout_s: float     # no fresh reading for this long = driver silent
      heartbeat_timeout_s: float       # ODrive heartbeat timeout
      fault_debounce_s: float          # a limit violation must last this long to fault, >= 0
      reconnect_backoff_max_s: float   # longest wait between reconnection attempts
    sim:                               # optional (simulated rig only)
      seed: int                        # >= 0
      physics_rate_hz: float           # (0, 10000]
      perturbation_force_n: float      # >= 0
      object: {shape: ball | cylinder, diameter_m, position_m: [x, y, z], mass_kg}
      pneumatics:
        regulator_time_constant_s, valve_switch_time_s: float  # > 0
        supply_conductance_m3_s, exhaust_conductance_m3_s: float  # > 0
        lines: {<every line name>: {volume_m3: > 0, leak_conductance_m3_s: >= 0,
                inlet_conductance_m3_s: > 0 (optional, default supply_conductance_m3_s),
                exhaust_conductance_m3_s: > 0 (optional, default the one above)}}
      fingers:                         # optional; the sim's TRUE finger physics, unknown to
        <finger name>:                 #   the stack (which sees only fingers.<name>)
          cable_stiffness_n_m: float   # optional, (0, 1e7]; default the FingerParams estimate
          cable_slack_m: float         # optional, [0, 0.05]; default 0
          friction_coefficient: float  # optional, (0, 2]; default the finger's jamming mu

    <structure> = {n_layers: int 1..200, stacks: int 1..20, gap_m: >= 0, strip_width_m,
                   strip_thickness_m, strip_length_m: (0, 1], youngs_modulus_pa: (0, 1e13],
                   poisson_ratio: [0, 0.5), friction_coefficient: (0, 2]}

Where things are: the types in :mod:`jamming_sim.rig_specs`, the validation in
:mod:`jamming_sim.rig_parser`; this module is the public entry point and re-exports the types.

Thread-safety: everything returned is immutable; the functions keep no state.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from jamming_sim.errors import RigConfigError
from jamming_sim.rig_parser import RigParser
from jamming_sim.rig_specs import (
    BehaviourDefaults,
    CanSpec,
    ChamberSensorSpec,
    FingerSpec,
    JammingStructureSpec,
    LineKind,
    LineSpec,
    PneumaticLineSpec,
    PneumaticsSpec,
    RegulatorSpec,
    RigDescription,
    SafetyLimits,
    ShapeLockSpec,
    SimFingerSpec,
    SimObjectSpec,
    SimSpec,
    ValveBoardSpec,
    ValveState,
    WatchdogSpec,
)

__all__ = [
    'BehaviourDefaults',
    'CanSpec',
    'ChamberSensorSpec',
    'FingerSpec',
    'JammingStructureSpec',
    'LineKind',
    'LineSpec',
    'PneumaticLineSpec',
    'PneumaticsSpec',
    'RegulatorSpec',
    'RigDescription',
    'SafetyLimits',
    'ShapeLockSpec',
    'SimFingerSpec',
    'SimObjectSpec',
    'SimSpec',
    'ValveBoardSpec',
    'ValveState',
    'WatchdogSpec',
    'load_rig_description',
    'parse_rig_description',
]


# --------------------------------------------------------------------------------------------
# Loading


def _check_duplicate_keys(node: Any) -> None:
    """Raise ``yaml.MarkedYAMLError`` at a repeated key (PyYAML would keep the last silently)."""
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                if key_node.value in seen:
                    raise yaml.MarkedYAMLError(
                        problem=f'duplicate key {key_node.value!r}',
                        problem_mark=key_node.start_mark,
                    )
                seen.add(key_node.value)
            _check_duplicate_keys(value_node)
    elif isinstance(node, yaml.SequenceNode):
        for item in node.value:
            _check_duplicate_keys(item)


def load_rig_description(path: str | os.PathLike[str]) -> RigDescription:
    """Read and validate the rig description at ``path``.

    :raises RigConfigError: the file cannot be read, is not YAML, or is not a valid description;
        the message starts with the path.
    """
    source = os.fspath(path)
    try:
        text = Path(source).read_text(encoding='utf-8')
    except OSError as exc:
        raise RigConfigError(f'{source}: cannot read the rig description: {exc}') from exc
    try:
        _check_duplicate_keys(yaml.compose(text, Loader=yaml.SafeLoader))
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RigConfigError(f'{source}: not valid YAML: {exc}') from exc
    return parse_rig_description(data, source)


def parse_rig_description(data: object, source: str = '<rig description>') -> RigDescription:
    """Validate an already loaded description (``source`` names it in error messages).

    :raises RigConfigError: the first problem found, naming ``source``, the key path and the need.
    """
    return RigParser(source).rig(data)
