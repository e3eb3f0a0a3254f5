"""The input checks of the ``jamming`` CLI: one layer, all of it before the stack is contacted.

Two halves, both ending in one line on stderr and exit code 2:

- argparse types (``type=``) for single arguments: quantities with units (sign, finiteness,
  range), seconds, counts, rig description files and output paths. argparse names the
  argument (``argument --tension: must be positive, got -5N``).
- :func:`check`, run on the parsed namespace, for what needs more than one argument or a file:
  line and finger names and the limits of the rig description (``--config``, else the default
  descriptions ``jamming up`` would use), the bag paths of ``bag``/``replay`` (whose options
  cli/bag_verbs.py declares), the folders ``up`` writes to. It raises :class:`InputError`.

The rig description is "known" when ``--config`` names one or a default one
(``config/rig_sim.yaml``, ``config/rig_real.yaml``, from the working directory or the installed
share folder) loads; with several defaults, a name or limit of any of them is accepted. A stack
brought up from another description needs ``--config`` on the client verbs too.
"""

from __future__ import annotations

import argparse
import functools
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jamming_control.cli import units
from jamming_control.errors import ConfigError, JammingControlError
from jamming_sim import cli_args

AMBIENT_PA = 101_325.0  # standard atmosphere: no vacuum is deeper (without a description)
MAX_PRESSURE_PA = 1.0e6  # 10 bar gauge: above any pneumatic line of this rig
MAX_TENSION_N = 1.0e4
MAX_TRAVEL_M = 10.0
MAX_WAIT_S = 86_400.0  # one day: a CLI call waits no longer
MAX_RUN_S = 1.0e7  # up --exit-after: about 116 days
MAX_COUNT = 1_000_000
BAG_PLOT_SUFFIXES = ('.png', '.pdf', '.svg')
# The player node's parameter ranges (nodes/player_node.py), so ROS would refuse the same.
REPLAY_RANGES = {'rate': (0.001, 1000.0), 'start_offset': (0.0, 1e9), 'duration': (0.0, 1e9),
                 'delay': (0.0, 3600.0)}


class InputError(ConfigError):
    """A command-line argument the CLI refuses; the message starts ``argument NAME:``."""

    def __init__(self, argument: str, message: str) -> None:
        super().__init__(f'argument {argument}: {cli_args.one_line(message)}')
        self.argument = argument


# --------------------------------------------------------------------------------------------
# argparse types


def _arg_type(parse: Callable[[str], Any], label: str) -> Callable[[str], Any]:
    def convert(text: str) -> Any:
        try:
            return parse(text)
        except (ConfigError, ValueError) as error:
            raise argparse.ArgumentTypeError(str(error)) from None

    convert.__name__ = label
    return convert


def _in_range(value: float, text: str, low: float | None, high: float | None,
              shown: Callable[[float], str], low_open: bool = True) -> float:
    too_low = low is not None and (value <= low if low_open else value < low)
    if too_low or (high is not None and value > high):
        if low == 0.0 and low_open and value <= 0.0:
            raise ConfigError(f"must be positive, got '{text}'")
        if low == 0.0 and value < 0.0:
            raise ConfigError(f"must not be negative, got '{text}'")
        left = '(' if low_open else '['
        lo = '-inf' if low is None else shown(low)
        hi = 'inf' if high is None else shown(high)
        raise ConfigError(f"must lie in {left}{lo}, {hi}], got '{text}'")
    return value


def _kpa(value: float) -> str:
    return f'{value / 1000.0:g}kPa'


def quantity(parse: Callable[[str, str], float], low: float | None, high: float | None,
             shown: Callable[[float], str], low_open: bool = True) -> Callable[[str], Any]:
    """An argparse type: ``parse(text, '')`` (a units.py parser) inside (low, high]."""
    def convert(text: str) -> float:
        return _in_range(parse(text, ''), text, low, high, shown, low_open)

    return _arg_type(convert, 'quantity')


def _vacuum_depth(text: str) -> float:
    depth = _in_range(units.pressure(text, ''), text, 0.0, AMBIENT_PA, _kpa)
    return -depth


VACUUM = _arg_type(_vacuum_depth, 'vacuum')
"""The depth of a vacuum, ``85kPa`` -> -85000.0 (signed gauge Pa), in (0, 101.325 kPa]."""
TOLERANCE = quantity(units.pressure, 0.0, AMBIENT_PA, _kpa)
PRESSURE = quantity(units.pressure, 0.0, MAX_PRESSURE_PA, _kpa)
TENSION = quantity(units.force, 0.0, MAX_TENSION_N, lambda v: f'{v:g}N')
TRAVEL = quantity(units.length, 0.0, MAX_TRAVEL_M, lambda v: f'{v:g}m')
DURATION = quantity(units.duration, 0.0, MAX_WAIT_S, lambda v: f'{v:g}s')
STIFFNESS = quantity(units.stiffness, 0.0, None, lambda v: f'{v:g}Nm2')


def _plain_seconds(text: str, what: str) -> float:
    """Seconds as a bare number (the options say "seconds") or with a unit (``5s``, ``500ms``)."""
    return units.parse_quantity(text, units.TIME_UNITS, what, default_unit='s')


SECONDS = quantity(_plain_seconds, 0.0, MAX_WAIT_S, lambda v: f'{v:g}')
"""A wait in seconds: a bare number or with s/ms, in (0, 86400]."""
RUN_SECONDS = quantity(_plain_seconds, 0.0, MAX_RUN_S, lambda v: f'{v:g}', low_open=False)
COUNT = cli_args.whole(1, MAX_COUNT)
RIG_FILE = cli_args.path_type(
    lambda path: cli_args.check_input_file(path, 'rig description', text=True))
OUTPUT_FILE = cli_args.path_type(cli_args.check_output_file)
OUTPUT_DIR = cli_args.path_type(cli_args.check_output_dir)


# --------------------------------------------------------------------------------------------
# the rig description


@dataclass(frozen=True)
class RigFacts:
    """What the CLI checks against: names and limits of one or more rig descriptions."""

    sources: tuple[str, ...]
    lines: tuple[str, ...]
    fingers: tuple[str, ...]
    vacuum_limit_pa: float  # most negative gauge setpoint any of them allows
    pressure_limit_pa: float
    max_tension_n: float
    # line -> the gauge setpoints its regulator takes (range_pa within the safety limits), Pa
    line_ranges: dict[str, tuple[float, float]]

    @property
    def named(self) -> str:
        return ', '.join(self.sources)


def _facts(descriptions: list[Any]) -> RigFacts:
    def union(names: Iterable[Iterable[str]]) -> tuple[str, ...]:
        return tuple(dict.fromkeys(name for group in names for name in group))

    ranges: dict[str, tuple[float, float]] = {}
    for d in descriptions:
        for name in d.lines:
            low, high = d.regulator_of(name).range_pa
            low, high = max(low, d.safety.vacuum_limit_pa), min(high, d.safety.pressure_limit_pa)
            known = ranges.get(name, (low, high))
            ranges[name] = (min(known[0], low), max(known[1], high))
    return RigFacts(
        sources=tuple(d.source for d in descriptions),
        lines=union(d.lines for d in descriptions),
        fingers=union(d.fingers for d in descriptions),
        vacuum_limit_pa=min(d.safety.vacuum_limit_pa for d in descriptions),
        pressure_limit_pa=max(d.safety.pressure_limit_pa for d in descriptions),
        max_tension_n=max(f.max_tension_n for d in descriptions for f in d.fingers.values()),
        line_ranges=ranges,
    )


@functools.lru_cache(maxsize=16)
def _parsed(path: str, _mtime_ns: int, _size: int) -> Any:
    from jamming_sim.rig_description import load_rig_description

    return load_rig_description(path)


def _load(path: str | Path) -> Any:
    """load_rig_description, parsed once per process for an unchanged file (stat key)."""
    info = os.stat(path)
    return _parsed(os.fspath(path), info.st_mtime_ns, info.st_size)


def load_description(path: str | Path, argument: str = '--config') -> Any:
    """The rig description at ``path``; InputError naming ``argument`` if it is not one."""
    from jamming_sim.errors import RigConfigError

    try:
        cli_args.check_input_file(Path(path), 'rig description', text=True)
        return _load(path)
    except (ValueError, RigConfigError) as error:
        raise InputError(argument, str(error)) from None
    except RecursionError:
        raise InputError(argument, f'{path}: not valid YAML (nested too deeply)') from None


def default_descriptions() -> list[str]:
    """The rig descriptions ``jamming up`` would use (sim and real) that exist."""
    from jamming_control.cli.up import _default_config

    try:
        paths = [_default_config(True), _default_config(False)]
    except JammingControlError:
        return []
    return [path for path in dict.fromkeys(paths) if Path(path).is_file()]


def known_rig(config: str | Path | None) -> RigFacts | None:
    """The facts of ``--config``, else of the default descriptions that load (None: none)."""
    from jamming_sim.errors import RigConfigError

    if config is not None:
        return _facts([load_description(config)])
    loaded = []
    for path in default_descriptions():
        try:
            loaded.append(_load(path))
        except (RigConfigError, OSError, UnicodeDecodeError):
            continue  # a broken default is not the user's input; the stack refuses it too
    return _facts(loaded) if loaded else None


def _check_names(argument: str, names: Iterable[str], known: tuple[str, ...], kind: str,
                 rig: RigFacts) -> None:
    for name in names:
        if name not in known:
            raise InputError(argument, f"unknown {kind} '{name}'; the rig description "
                                       f"({rig.named}) has {', '.join(known)} (give another "
                                       'with --config)')


def _check_at_most(argument: str, value: float, limit: float, text: str, source: str) -> None:
    if value > limit:
        raise InputError(argument, f'{text} is beyond the rig limit of {source}')


# --------------------------------------------------------------------------------------------
# bag paths


def check_bag(path: Path | str, argument: str = 'path') -> None:
    """An existing bag: a directory with metadata.yaml or .mcap files, or an MCAP file."""
    from jamming_control.bag._scan import check_magic
    from jamming_control.errors import BagFormatError

    try:
        path = cli_args.check_path_text(path)
    except ValueError as error:
        raise InputError(argument, str(error)) from None
    if not path.exists():
        raise InputError(argument, f'{path} does not exist')
    if path.is_dir():
        if not (path / 'metadata.yaml').is_file() and not any(path.glob('*.mcap')):
            raise InputError(argument, f'{path} holds no metadata.yaml and no .mcap file: '
                                       'not a bag')
        return
    if not path.is_file():
        raise InputError(argument, f'{path} is not a regular file or directory: not a bag')
    try:
        with open(path, 'rb') as stream:
            head = stream.read(16)
    except OSError as error:
        raise InputError(argument, f'{path} cannot be read ({error.strerror})') from None
    try:
        check_magic(path, head)
    except BagFormatError as error:
        raise InputError(argument, f'{error}: not a bag') from None


def _path_check(argument: str, check: Callable[[Path], Path], path: Path | str) -> None:
    try:
        check(cli_args.check_path_text(path))
    except ValueError as error:
        raise InputError(argument, str(error)) from None


# --------------------------------------------------------------------------------------------
# the post-parse check


def _set_pressure_value(args: argparse.Namespace, rig: RigFacts | None) -> float:
    """The gauge setpoint of ``set-pressure LINE 16kPa`` or ``LINE vacuum 85kPa`` (Pa)."""
    words = list(args.value)
    form = 'write a gauge pressure like 16kPa or -20kPa, or "vacuum 85kPa"'
    if words[0] == 'vacuum':
        if len(words) != 2:
            raise InputError('PRESSURE', form)
        try:
            value = VACUUM(words[1])
        except argparse.ArgumentTypeError as error:
            raise InputError('PRESSURE', f'vacuum {error}') from None
    elif len(words) == 1:
        try:
            value = units.pressure(words[0], '')
        except ConfigError as error:
            raise InputError('PRESSURE', str(error)) from None
    else:
        raise InputError('PRESSURE', form)
    low, high = -AMBIENT_PA, MAX_PRESSURE_PA
    where = 'one atmosphere of vacuum'
    if rig is not None and args.line in rig.line_ranges:
        low, high = rig.line_ranges[args.line]
        where = (f"line {args.line}: its regulator's range_pa within the safety limits of "
                 f'{rig.named}')
    if not low <= value <= high:
        raise InputError('PRESSURE', f'{_kpa(value)} gauge is outside [{_kpa(low)}, '
                                     f'{_kpa(high)}] ({where})')
    return float(value)


def _check_goal_limits(args: argparse.Namespace, rig: RigFacts) -> None:
    vacuum = getattr(args, 'vacuum', None)
    if vacuum is not None:
        _check_at_most('--vacuum', -vacuum, -rig.vacuum_limit_pa, f'a vacuum of {_kpa(-vacuum)}',
                       f'{_kpa(-rig.vacuum_limit_pa)} (safety.vacuum_limit_pa of {rig.named})')
    actuator = getattr(args, 'actuator', None)
    if actuator is not None:
        _check_at_most('--actuator', actuator, rig.pressure_limit_pa, _kpa(actuator),
                       f'{_kpa(rig.pressure_limit_pa)} (safety.pressure_limit_pa of '
                       f'{rig.named})')
    tension = getattr(args, 'tension', None)
    if tension is not None:
        _check_at_most('--tension', tension, rig.max_tension_n, f'{tension:g}N',
                       f'{rig.max_tension_n:g}N (fingers.*.max_tension_n of {rig.named})')


def _check_rig_verbs(verb: str, args: argparse.Namespace) -> None:
    rig = known_rig(getattr(args, 'config', None))
    if rig is not None and verb in {'set-pressure', 'valve'}:
        _check_names('line', [args.line], rig.lines, 'line', rig)
    if verb == 'set-pressure':
        args.setpoint_pa = _set_pressure_value(args, rig)
    if rig is None:
        return
    if verb in {'jam', 'unjam', 'grasp'}:
        _check_names('fingers', args.fingers, rig.fingers, 'finger', rig)
    if verb == 'stiffness' and args.finger:
        _check_names('--finger', [args.finger], rig.fingers, 'finger', rig)
    _check_goal_limits(args, rig)


def _check_up(args: argparse.Namespace) -> None:
    if args.config is not None:
        description = load_description(args.config)
        if args.sim and description.sim is None:
            raise InputError('--config', f'{args.config}: --sim needs a rig description with a '
                                         'sim section')
    _path_check('--log-dir', cli_args.check_output_dir, args.log_dir)
    if args.record:
        _path_check('--bag-dir', cli_args.check_output_dir, args.bag_dir)
    if args.sim and args.run_dir:
        _path_check('--run-dir', cli_args.check_output_dir, args.run_dir)
    if getattr(args, 'calibration', None):
        _path_check('--calibration', lambda path: cli_args.check_input_file(
            path, 'calibration file', text=True), args.calibration)


def _check_bag_verbs(args: argparse.Namespace) -> None:
    check_bag(args.path)
    sub = args.bag_verb
    if sub == 'export':
        _path_check('--out', cli_args.check_output_dir, args.out)
    elif sub == 'plot':
        _path_check('--out', lambda p: cli_args.check_output_file(
            p, 'plot file', suffixes=BAG_PLOT_SUFFIXES), args.out)
    elif sub == 'recover' and args.out is not None:
        _path_check('--out', lambda p: cli_args.check_output_file(
            p, 'recovered copy', overwrite=False), args.out)


def _check_replay(args: argparse.Namespace) -> None:
    check_bag(args.path)
    for dest, (low, high) in REPLAY_RANGES.items():
        _number('--' + dest.replace('_', '-'), getattr(args, dest), low, high)
    _check_patterns('--allow', args.allow)
    from jamming_control.nodes.player_node import parse_remap

    try:
        parse_remap(args.remap)
    except ConfigError as error:
        raise InputError('--remap', str(error)) from None


def _check_patterns(option: str, patterns: Iterable[str]) -> None:
    for pattern in patterns:
        try:
            re.compile(pattern)
        except re.error as error:
            raise InputError(option, f"'{pattern}' is not a regular expression "
                                     f'({error})') from None


def _check_topic_names(option: str, names: Iterable[str]) -> None:
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    for name in names:
        try:
            validate_topic_name(name)
        except InvalidTopicNameException as error:
            raise InputError(option, f"'{name}' is not a ROS topic name "
                                     f'({cli_args.one_line(str(error))})') from None


def _check_record(args: argparse.Namespace) -> None:
    _number('--timeout', args.timeout, 0.0, MAX_WAIT_S, low_open=True)
    if args.record_verb == 'start':
        _check_topic_names('--topics', args.topics)
        _check_patterns('--regex', args.regex)


def _check_echo(args: argparse.Namespace) -> None:
    _check_topic_names('topic', [args.topic])
    if args.type:
        from jamming_control.cli.ros_client import import_type

        try:
            import_type(args.type)
        except JammingControlError as error:
            raise InputError('--type', str(error)) from None


def _number(option: str, value: object, low: float, high: float, low_open: bool = False) -> None:
    try:
        cli_args.check_float('', value, low, high, low_open=low_open)
    except ValueError as error:
        raise InputError(option, str(error)) from None


def _check_view(args: argparse.Namespace) -> None:
    for option, port in (('--port', args.port), ('--bridge-port', args.bridge_port)):
        if not 1 <= port <= 65_535:
            raise InputError(option, f'a TCP port is 1 to 65535, got {port}')
    if args.port == args.bridge_port and not args.no_bridge:
        raise InputError('--bridge-port', f'the page already uses port {args.port}')
    _number('--exit-after', args.exit_after, 0.0, MAX_RUN_S)
    if not args.no_bridge:
        _path_check('--log-dir', cli_args.check_output_dir, args.log_dir)


def _check_probe(args: argparse.Namespace) -> None:
    if args.config is not None:
        load_description(args.config)
    if args.write:
        _path_check('--write', lambda p: cli_args.check_output_file(
            p, 'rig description', suffixes=('.yaml', '.yml')), args.write)
    _number('--listen', args.listen, 0.0, 60.0, low_open=True)
    for port in args.ports or []:
        try:
            exists = cli_args.check_path_text(port).exists()
        except ValueError as error:
            raise InputError('--ports', str(error)) from None
        if not exists:
            raise InputError('--ports', f'{port} does not exist')


def check(args: argparse.Namespace) -> None:
    """Check what argparse alone cannot; raises InputError (-> exit 2) before any work.

    Also stores the parsed set-pressure setpoint as ``args.setpoint_pa``. Blocking only for
    reading small files (rig descriptions, the first bytes of a bag).
    """
    verb = args.verb
    if verb in {'jam', 'unjam', 'lock', 'grasp', 'stiffness', 'set-pressure', 'valve'}:
        _check_rig_verbs(verb, args)
    elif verb == 'up':
        _check_up(args)
    elif verb == 'demo':
        if args.config is not None:
            load_description(args.config)
        if args.run_dir:
            _path_check('--run-dir', cli_args.check_output_dir, args.run_dir)
        _path_check('--out', cli_args.check_output_dir, args.out)
    elif verb == 'bag':
        _check_bag_verbs(args)
    elif verb == 'replay':
        _check_replay(args)
    elif verb == 'echo':
        _check_echo(args)
    elif verb == 'record':
        _check_record(args)
    elif verb == 'characterize':
        rig = known_rig(args.config)
        if rig is not None:
            _check_names('--lines', args.lines or [], rig.lines, 'line', rig)
            _check_names('--fingers', args.fingers or [], rig.fingers, 'finger', rig)
    elif verb == 'config' and getattr(args, 'calibration', None):
        _path_check('--calibration', lambda path: cli_args.check_input_file(
            path, 'calibration file', text=True), args.calibration)
    elif verb == 'view':
        _check_view(args)
    elif verb == 'probe':
        _check_probe(args)
