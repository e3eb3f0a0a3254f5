"""The rig description's types: frozen dataclasses and enums, in SI units.

:mod:`jamming_sim.rig_description` documents the YAML schema they are read from.

Thread-safety: every value is immutable.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from types import MappingProxyType


class LineKind(Enum):
    """What feeds a line; values match ``LineState.KIND_*``."""

    VACUUM = 0
    PRESSURE = 1


class ValveState(IntEnum):
    """State of a line's two valves; values match ``LineState.VALVE_*``."""

    UNKNOWN = 0
    PRESSURIZE = 1
    HOLD = 2
    VENT = 3


@dataclass(frozen=True)
class RegulatorSpec:
    """One pressure or vacuum regulator (an Alicat on a serial port)."""

    name: str
    kind: LineKind
    port: str
    baud: int
    unit_id: str
    device_units: str
    range_pa: tuple[float, float]  # gauge, Pa, (min, max)
    poll_rate_hz: float
    command_timeout_s: float


@dataclass(frozen=True)
class ValveBoardSpec:
    """The relay board driving every line's inlet and exhaust valve.

    ``model`` names a board of :data:`jamming_control.devices.capabilities.NUMATO_BOARDS`;
    ``channels`` is its relay count.
    """

    model: str
    port: str
    baud: int
    channels: int
    poll_rate_hz: float
    command_timeout_s: float


@dataclass(frozen=True)
class ChamberSensorSpec:
    """A line's chamber pressure sensor on an analog input of the valve board.

    Ratiometric output: 10 % of supply at ``range_pa[0]``, 90 % at ``range_pa[1]`` (gauge Pa),
    read as a 10-bit count (the Honeywell ABP / TruStability transfer function).
    """

    adc_channel: int
    range_pa: tuple[float, float]


@dataclass(frozen=True)
class LineSpec:
    """One pneumatic line: its regulator and its two relay channels."""

    name: str
    kind: LineKind
    regulator: str
    inlet_channel: int
    exhaust_channel: int
    safe_state: ValveState
    sensor: ChamberSensorSpec | None = None


@dataclass(frozen=True)
class CanSpec:
    """The CAN bus of the turnbuckle drives (a python-can interface name and channel)."""

    interface: str
    channel: str
    bitrate: int


@dataclass(frozen=True)
class JammingStructureSpec:
    """A laminar jamming structure: ``stacks`` stacks of ``n_layers`` strips each."""

    n_layers: int
    stacks: int
    gap_m: float
    strip_width_m: float  # b
    strip_thickness_m: float  # h
    strip_length_m: float  # L
    youngs_modulus_pa: float  # E
    poisson_ratio: float  # nu
    friction_coefficient: float  # mu


@dataclass(frozen=True)
class FingerSpec:
    """One cable-driven finger: its turnbuckle drive and its jamming structure."""

    name: str
    node_id: int
    line: str
    travel_per_motor_rev_m: float
    torque_to_tension_n_per_nm: float
    travel_limits_m: tuple[float, float]
    max_tension_n: float
    home_travel_m: float
    max_speed_m_s: float
    fingertip_radius_m: float
    jamming: JammingStructureSpec
    substrate_bending_stiffness_nm2: float | None  # None: geometric mean of jammed/unjammed


@dataclass(frozen=True)
class ShapeLockSpec:
    """The shape-lock actuator: a bending actuator with a jamming structure on its ventral side."""

    pressure_line: str
    jamming_line: str
    actuator_length_m: float
    jamming: JammingStructureSpec


@dataclass(frozen=True)
class BehaviourDefaults:
    """Defaults of the behaviours (a goal field of 0 takes the value here).

    Pressures gauge Pa (negative = vacuum), tensions N, travels m, speeds m/s, times s, torque N m.
    A line counts as jammed at or below ``jammed_threshold_pa`` and as vented when
    ``|p| <= vent_threshold_pa``. While a cable is tensioned, its target tension or a torque
    rise counts once it has lasted ``tension_confirm_time_s``, or at once when the cable has
    moved ``tension_confirm_travel_m`` since the tensioning began (the rotor's acceleration,
    which the current-based tension estimate also carries, is over by then).
    """

    jam_vacuum_pa: float
    jam_tolerance_pa: float
    jam_timeout_s: float
    jammed_threshold_pa: float
    vent_threshold_pa: float
    vent_timeout_s: float
    lock_actuator_pressure_pa: float
    lock_vacuum_pa: float
    lock_settle_time_s: float
    lock_tolerance_pa: float
    lock_timeout_s: float
    pinch_target_tension_n: float
    wrap_target_tension_n: float
    grasp_max_travel_m: float
    grasp_speed_m_s: float
    grasp_timeout_s: float
    tension_tolerance_n: float
    tension_confirm_time_s: float
    tension_confirm_travel_m: float
    contact_torque_rise_nm: float
    contact_stall_travel_m: float
    contact_stall_time_s: float
    hold_band_pa: float
    release_speed_m_s: float
    release_timeout_s: float
    home_tolerance_m: float
    stiffness_timeout_s: float


@dataclass(frozen=True)
class SafetyLimits:
    """Hard limits checked before any command is sent and watched while the rig runs."""

    vacuum_limit_pa: float
    pressure_limit_pa: float
    pressure_fault_margin_pa: float
    tension_fault_margin_n: float
    max_cable_speed_m_s: float


@dataclass(frozen=True)
class WatchdogSpec:
    """Times after which silence or a violation becomes a fault, s."""

    observation_timeout_s: float
    heartbeat_timeout_s: float
    fault_debounce_s: float
    reconnect_backoff_max_s: float


@dataclass(frozen=True)
class SimObjectSpec:
    """The simulated object to grasp, in the grasper frame."""

    shape: str  # "ball" or "cylinder"
    diameter_m: float
    position_m: tuple[float, float, float]
    mass_kg: float


@dataclass(frozen=True)
class PneumaticLineSpec:
    """Simulated chamber of one line (envelope plus tubing); None = the pneumatics' value."""

    volume_m3: float
    leak_conductance_m3_s: float
    inlet_conductance_m3_s: float | None = None
    exhaust_conductance_m3_s: float | None = None


@dataclass(frozen=True)
class SimFingerSpec:
    """The sim's true physics of one finger (None = the default of the simulator)."""

    cable_stiffness_n_m: float | None = None
    cable_slack_m: float | None = None
    friction_coefficient: float | None = None


@dataclass(frozen=True)
class PneumaticsSpec:
    """Simulated pneumatics: regulator and valve dynamics, chambers."""

    regulator_time_constant_s: float
    valve_switch_time_s: float
    supply_conductance_m3_s: float
    exhaust_conductance_m3_s: float
    lines: Mapping[str, PneumaticLineSpec]


@dataclass(frozen=True)
class SimSpec:
    """Settings of the simulated rig."""

    seed: int
    physics_rate_hz: float
    perturbation_force_n: float
    object: SimObjectSpec
    pneumatics: PneumaticsSpec
    fingers: Mapping[str, SimFingerSpec] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class RigDescription:
    """The whole rig. Mappings are keyed by name in file order (read-only views)."""

    source: str
    name: str
    ambient_pressure_pa: float
    run_dir: str | None
    regulators: Mapping[str, RegulatorSpec]
    valve_board: ValveBoardSpec
    lines: Mapping[str, LineSpec]
    can: CanSpec
    fingers: Mapping[str, FingerSpec]
    shape_lock: ShapeLockSpec
    behaviour: BehaviourDefaults
    safety: SafetyLimits
    watchdog: WatchdogSpec
    sim: SimSpec | None

    def regulator_of(self, line: str) -> RegulatorSpec:
        """Return the regulator feeding ``line``; raises ``KeyError`` for an unknown line."""
        return self.regulators[self.lines[line].regulator]

    def lines_of_regulator(self, regulator: str) -> tuple[str, ...]:
        """Return the names of the lines fed by ``regulator`` (file order)."""
        return tuple(n for n, spec in self.lines.items() if spec.regulator == regulator)
