"""``jamming``: the everyday operations of the grasper, each a thin client of the stack's ROS API.

Exit codes: 0 done; 1 the behaviour or command failed (the reason is printed); 2 bad input;
3 the stack did not answer (not running?); 130 cancelled with Ctrl-C. ``--json`` prints one JSON
object for scripts instead of the human text. Every input is checked before the stack is
contacted (cli/validation.py); every error is one line on stderr, never a traceback.

Every verb names its ``ros2`` equivalent in ``jamming VERB --help``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from jamming_control.cli import validation as check
from jamming_control.errors import ConfigError, JammingControlError, StackUnreachableError
from jamming_sim import cli_args

EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_UNREACHABLE, EXIT_CANCELLED = 0, 1, 2, 3, 130
VALVE_STATES = {'pressurize': 1, 'hold': 2, 'vent': 3}


def _epilog(text: str) -> str:
    return f'ROS 2 equivalent:\n  {text}'


def _kpa(value: float) -> str:
    return 'n/a' if not math.isfinite(value) else f'{value / 1000.0:+.1f} kPa'


def _snapshot_line(measured: Any) -> str:
    lines = ' '.join(f'{n} {_kpa(p)}' for n, p in zip(measured.line_names,
                                                     measured.line_pressures_pa, strict=False))
    cables = ' '.join(f'{n} {t:.1f} N {x * 1000:.1f} mm' for n, t, x in zip(
        measured.finger_names, measured.cable_tensions_n, measured.cable_travels_m,
        strict=False))
    return f'{lines} | {cables}'.strip(' |')


class Printer:
    """Human output with a live progress line, or JSON for scripts."""

    def __init__(self, as_json: bool) -> None:
        self.as_json = as_json
        self._progress = False
        self._phase = ''
        self._tty = sys.stderr.isatty()

    def progress(self, feedback: Any) -> None:
        """One live line on a terminal; elsewhere (logs, pipes) one line per phase."""
        if self.as_json:
            return
        measured = _snapshot_line(feedback.measured)
        text = f'[{feedback.phase}] {feedback.elapsed_s:5.1f} s  {measured}'
        if self._tty:
            sys.stderr.write('\r' + text[:160].ljust(160))
            self._progress = True
        elif feedback.phase != self._phase:
            sys.stderr.write(text + '\n')
        self._phase = feedback.phase
        sys.stderr.flush()

    def done(self, payload: dict[str, Any], text: str) -> None:
        if self._progress:
            sys.stderr.write('\n')
        if self.as_json:
            print(json.dumps(payload, default=str))
        else:
            print(text)


def _result_payload(result: Any) -> dict[str, Any]:
    from jamming_control.cli.ros_client import message_to_dict

    payload = message_to_dict(result)
    return payload if isinstance(payload, dict) else {'result': payload}


def _run_goal(args: argparse.Namespace, action_type: Any, name: str, goal: Any) -> int:
    from jamming_control.cli.ros_client import GoalCancelled, RosClient

    printer = Printer(args.json)
    with RosClient() as ros:
        try:
            result = ros.send_goal(action_type, name, goal, printer.progress,
                                   timeout=args.timeout)
        except GoalCancelled as cancelled:
            printer.done({'success': False, 'cancelled': True,
                          **_result_payload(cancelled.result)},
                         f'cancelled: {cancelled.result.message}')
            return EXIT_CANCELLED
    printer.done(_result_payload(result), ('ok: ' if result.success else 'FAILED: ')
                 + result.message)
    return EXIT_OK if result.success else EXIT_FAILED


# ------------------------------------------------------------------------------ behaviours
def cmd_jam(args: argparse.Namespace) -> int:
    from jamming_interfaces.action import Jam

    # A goal field of 0 takes the configured default; the options refuse 0 (validation.py).
    goal = Jam.Goal(fingers=args.fingers, unjam=args.verb == 'unjam')
    if args.verb == 'jam':
        goal.vacuum_pa = args.vacuum or 0.0
    goal.tolerance_pa = args.tolerance or 0.0
    goal.timeout_s = args.goal_timeout or 0.0
    return _run_goal(args, Jam, 'jam', goal)


def cmd_lock(args: argparse.Namespace) -> int:
    from jamming_interfaces.action import ShapeLock

    goal = ShapeLock.Goal(unlock=args.verb == 'unlock')
    if args.verb == 'lock':
        goal.actuator_pressure_pa = args.actuator or 0.0
        goal.vacuum_pa = args.vacuum or 0.0
        goal.settle_time_s = args.settle or 0.0
    return _run_goal(args, ShapeLock, 'shape_lock', goal)


def cmd_grasp(args: argparse.Namespace) -> int:
    from jamming_interfaces.action import Grasp

    goal = Grasp.Goal(grasp_type=Grasp.Goal.PINCH if args.kind == 'pinch' else Grasp.Goal.WRAP,
                      fingers=args.fingers, jam_after_wrap=args.jam_after)
    goal.vacuum_pa = args.vacuum or 0.0
    goal.target_tension_n = args.tension or 0.0
    goal.max_travel_m = args.max_travel or 0.0
    return _run_goal(args, Grasp, 'grasp', goal)


def cmd_release(args: argparse.Namespace) -> int:
    from jamming_interfaces.action import Release

    return _run_goal(args, Release, 'release', Release.Goal(keep_vacuum=args.keep_vacuum))


def cmd_stiffness(args: argparse.Namespace) -> int:
    from jamming_interfaces.action import SetStiffness

    goal = SetStiffness.Goal(finger=args.finger or '', bending_stiffness_nm2=args.value)
    return _run_goal(args, SetStiffness, 'set_stiffness', goal)


# ------------------------------------------------------------------------------ direct commands
def _service(args: argparse.Namespace, srv_type: Any, name: str, request: Any,
             ok_field: str = 'accepted') -> int:
    from jamming_control.cli.ros_client import RosClient, message_to_dict

    with RosClient() as ros:
        response = ros.call(srv_type, name, request, timeout=args.timeout)
    ok = bool(getattr(response, ok_field))
    Printer(args.json).done(message_to_dict(response),
                            ('ok: ' if ok else 'REFUSED: ') + response.message)
    return EXIT_OK if ok else EXIT_FAILED


def cmd_set_pressure(args: argparse.Namespace) -> int:
    from jamming_interfaces.srv import SetLinePressure

    # args.setpoint_pa: the PRESSURE words checked and converted by validation.check
    return _service(args, SetLinePressure, 'set_line_pressure',
                    SetLinePressure.Request(line=args.line, setpoint_pa=args.setpoint_pa))


def cmd_valve(args: argparse.Namespace) -> int:
    from jamming_interfaces.srv import SetValveState

    return _service(args, SetValveState, 'set_line_valve',
                    SetValveState.Request(line=args.line, state=VALVE_STATES[args.state]))


def cmd_trigger(args: argparse.Namespace) -> int:
    from std_srvs.srv import Trigger

    return _service(args, Trigger, args.verb, Trigger.Request(), ok_field='success')


# ------------------------------------------------------------------------------ status / echo
def _status_text(state: Any) -> str:
    from jamming_interfaces.msg import Connection, LineState

    valve = {LineState.VALVE_PRESSURIZE: 'PRESSURIZE', LineState.VALVE_HOLD: 'HOLD',
             LineState.VALVE_VENT: 'VENT'}
    link = {Connection.STATE_CONNECTED: 'ok', Connection.STATE_CONNECTING: 'reconnecting',
            Connection.STATE_DISCONNECTED: 'DISCONNECTED', Connection.STATE_SILENT: 'SILENT',
            Connection.STATE_FAULT: 'FAULT'}
    out = [f'mode      {state.mode_name}'
           + (f'   behaviour {state.active_behaviour} ({state.phase})'
              if state.active_behaviour else '')]
    if state.fault:
        out.append(f'fault     {state.fault}')
    out.append('lines     name          pressure     setpoint     valve       regulator')
    for line in state.lines:
        shown = _kpa(line.measured_pa) if line.valid else 'no reading'
        out.append(f'          {line.name:<13} {shown:<12} {_kpa(line.setpoint_pa):<12} '
                   f'{valve.get(line.valve_state, "UNKNOWN"):<11} '
                   f'{line.connection.device} {link.get(line.connection.state, "?")}'
                   + (f' ({line.connection.detail})' if line.connection.detail else ''))
    out.append('fingers   name     jammed  vacuum       tension   travel    contact  EI model')
    for finger in state.fingers:
        out.append(f'          {finger.name:<8} {"yes" if finger.jammed else "no":<7} '
                   f'{_kpa(finger.vacuum_pa):<12} {finger.cable_tension_n:5.1f} N   '
                   f'{finger.cable_travel_m * 1000:5.1f} mm  '
                   f'{"yes" if finger.contact else "no":<8} '
                   f'{finger.predicted_bending_stiffness_nm2:.3g} N m^2')
    return '\n'.join(out)


def cmd_status(args: argparse.Namespace) -> int:
    from jamming_control.cli.ros_client import RosClient, message_to_dict
    from jamming_control.nodes.driver_base import LATCHED_QOS
    from jamming_interfaces.msg import GrasperState

    with RosClient() as ros:
        while True:
            messages = ros.messages(GrasperState, 'grasper_state', 1, args.wait, LATCHED_QOS)
            if not messages:
                if args.json:
                    Printer(True).done({'error': 'no grasper_state'}, '')
                raise StackUnreachableError(f'no grasper_state received within {args.wait:g} s: '
                                            'is the stack up? (jamming up --sim)')
            state = messages[0]
            Printer(args.json).done(message_to_dict(state), _status_text(state))
            if not args.watch:
                return EXIT_OK
            time.sleep(1.0)


def cmd_echo(args: argparse.Namespace) -> int:
    import yaml

    from jamming_control.cli.ros_client import RosClient, import_type, message_to_dict

    with RosClient() as ros:
        type_name = args.type or ros.topic_type(args.topic)
        msg_type = import_type(type_name)
        messages = ros.messages(msg_type, args.topic, args.count, args.wait,
                                ros.qos_for(args.topic))
    if not messages:
        raise StackUnreachableError(f'no message on {args.topic} within {args.wait:g} s')
    for msg in messages:
        data = message_to_dict(msg)
        print(json.dumps(data, default=str) if args.json
              else yaml.safe_dump(data, sort_keys=False).rstrip() + '\n---')
    return EXIT_OK


# ------------------------------------------------------------------------------ offline verbs
def cmd_design(args: argparse.Namespace) -> int:
    from jamming_sim.design_cli import main as design_main

    return int(design_main(args.rest, prog='jamming design'))


def cmd_config(args: argparse.Namespace) -> int:
    from jamming_control.bringup.params import render_parameters

    description = check.load_description(args.rig, 'rig')
    if args.action == 'check':
        print(f"{args.rig}: rig '{description.name}' is valid: {len(description.lines)} lines, "
              f'{len(description.fingers)} fingers, {len(description.regulators)} regulators')
        if getattr(args, 'calibration', None):
            from jamming_control.characterize.calibration import load_calibration

            cal = load_calibration(args.calibration, description)
            print(f'{args.calibration}: calibration of {cal.rig!r} ({cal.created_utc}) is valid '
                  f'for it: {len(cal.lines)} lines, {len(cal.fingers)} fingers')
        return EXIT_OK
    text = render_parameters(description, args.rig)
    if args.out:
        try:
            with open(args.out, 'w', encoding='utf-8') as stream:
                stream.write(text)
        except OSError as error:  # checked before; the disk can still fill up
            raise JammingControlError(f'cannot write {args.out}: {error.strerror}') from None
        print(f'wrote {args.out}')
    else:
        print(text, end='')
    return EXIT_OK


def cmd_up(args: argparse.Namespace) -> int:
    from jamming_control.cli.up import bring_up

    return bring_up(args)


# ------------------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    parser = cli_args.Parser(
        prog='jamming', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='verb', required=True, metavar='VERB')

    def verb(name: str, help_text: str, ros2: str, handler: Callable[[argparse.Namespace], int],
             timeout: float = 120.0) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=_epilog(ros2),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument('--json', action='store_true', help='print one JSON object')
        p.add_argument('--timeout', type=check.SECONDS, default=timeout,
                       help='give up waiting for the stack after this many seconds '
                            f'(0 < s <= {check.MAX_WAIT_S:g})')
        p.set_defaults(handler=handler)
        return p

    status = verb('status', 'one screen: mode, lines, fingers, connections, faults',
                  'ros2 topic echo --once /grasper_state', cmd_status)
    status.add_argument('--watch', action='store_true', help='refresh every second')
    status.add_argument('--wait', type=check.SECONDS, default=5.0,
                        help='seconds to wait for the state')

    for name, text in (('jam', 'jam fingers: vacuum to a target and wait until reached'),
                       ('unjam', 'unjam fingers: vent their jamming lines')):
        p = verb(name, text, "ros2 action send_goal --feedback /jam jamming_interfaces/action/Jam "
                 f"\"{{fingers: [], unjam: {str(name == 'unjam').lower()}, "
                 'vacuum_pa: -85000.0}"', cmd_jam)
        p.add_argument('fingers', nargs='*', help='finger names (default: all)')
        if name == 'jam':
            p.add_argument('--vacuum', type=check.VACUUM,
                           help='vacuum depth, e.g. 85kPa (default: configured)')
        p.add_argument('--tolerance', type=check.TOLERANCE,
                       help='e.g. 3kPa (default: configured)')
        p.add_argument('--goal-timeout', type=check.DURATION,
                       help='e.g. 5s (default: configured)')
        _config_option(p)

    lock = verb('lock', 'shape lock: pressurize the actuator, jam, vent the actuator',
                'ros2 action send_goal --feedback /shape_lock jamming_interfaces/action/ShapeLock '
                '"{actuator_pressure_pa: 16000.0, vacuum_pa: -85000.0}"', cmd_lock)
    lock.add_argument('--actuator', type=check.PRESSURE,
                      help='actuator gauge pressure, e.g. 16kPa')
    lock.add_argument('--vacuum', type=check.VACUUM, help='jamming vacuum depth, e.g. 85kPa')
    lock.add_argument('--settle', type=check.DURATION, help='wait after pressurizing, e.g. 1s')
    _config_option(lock)
    verb('unlock', 'release the shape lock (vent its jamming line)',
         'ros2 action send_goal /shape_lock jamming_interfaces/action/ShapeLock "{unlock: true}"',
         cmd_lock)

    grasp = verb('grasp', 'pinch (jammed fingers) or wrap (soft fingers) an object',
                 'ros2 action send_goal --feedback /grasp jamming_interfaces/action/Grasp '
                 '"{grasp_type: 0}"   # 0 PINCH, 1 WRAP', cmd_grasp, timeout=300.0)
    grasp.add_argument('kind', choices=['pinch', 'wrap'])
    grasp.add_argument('fingers', nargs='*', help='finger names (default: all)')
    grasp.add_argument('--vacuum', type=check.VACUUM,
                       help='pinch: jamming vacuum depth, e.g. 85kPa')
    grasp.add_argument('--tension', type=check.TENSION,
                       help='stop tensioning at this cable tension, e.g. 15N')
    grasp.add_argument('--max-travel', type=check.TRAVEL,
                       help='never pull more cable than this, e.g. 30mm')
    grasp.add_argument('--jam-after', action='store_true', help='wrap: jam once wrapped')
    _config_option(grasp)

    release = verb('release', 'relax the cables to home and vent the jamming lines',
                   'ros2 action send_goal /release jamming_interfaces/action/Release "{}"',
                   cmd_release)
    release.add_argument('--keep-vacuum', action='store_true', help='only relax the cables')

    stiff = verb('stiffness', "set a finger's bending stiffness through the model's vacuum",
                 'ros2 action send_goal /set_stiffness jamming_interfaces/action/SetStiffness '
                 '"{finger: left, bending_stiffness_nm2: 0.006}"', cmd_stiffness)
    stiff.add_argument('value', type=check.STIFFNESS, help='bending stiffness E I, e.g. 0.006Nm2')
    stiff.add_argument('--finger', help='finger name (default: all)')
    _config_option(stiff)

    setp = verb('set-pressure', "set a line's regulator setpoint (gauge)",
                'ros2 service call /set_line_pressure jamming_interfaces/srv/SetLinePressure '
                '"{line: actuator, setpoint_pa: 16000.0}"', cmd_set_pressure, timeout=10.0)
    setp.add_argument('line')
    setp.add_argument('value', nargs='+', metavar='PRESSURE',
                      help='gauge pressure like 16kPa, or "vacuum 85kPa"')
    _config_option(setp)
    valve = verb('valve', 'set a line to pressurize, hold or vent',
                 'ros2 service call /set_line_valve jamming_interfaces/srv/SetValveState '
                 '"{line: actuator, state: 3}"   # 1 PRESSURIZE, 2 HOLD, 3 VENT', cmd_valve,
                 timeout=10.0)
    valve.add_argument('line')
    valve.add_argument('state', choices=list(VALVE_STATES))
    _config_option(valve)
    verb('estop', 'emergency stop: motors idle, regulators 0 Pa, lines safe',
         'ros2 service call /estop std_srvs/srv/Trigger', cmd_trigger, timeout=10.0)
    verb('reset', 'clear a latched FAULT or ESTOP (the rig is then in HOLD)',
         'ros2 service call /reset std_srvs/srv/Trigger', cmd_trigger, timeout=10.0)

    echo = verb('echo', 'print messages of any topic as YAML',
                'ros2 topic echo TOPIC', cmd_echo)
    echo.add_argument('topic')
    echo.add_argument('--type', help='pkg/msg/Type (default: from the graph)')
    echo.add_argument('--count', type=check.COUNT, default=1,
                      help=f'messages to print (1 to {check.MAX_COUNT})')
    echo.add_argument('--wait', type=check.SECONDS, default=5.0,
                      help='seconds to wait for them')

    up = verb('up', 'bring up the stack (and the simulated rig) without ros2 launch',
              'ros2 launch jamming_control rig.launch.py sim:=true', cmd_up)
    up.add_argument('--sim', action='store_true', help='start the simulated rig first')
    up.add_argument('--part', choices=('all', 'rig', 'supervisor'), default='all',
                    help='rig: the simulator (with --sim) and the drivers (the rig computer); '
                         'supervisor: mode manager, recorder, view (the workstation); '
                         'all (default)')
    up.add_argument('--config', type=check.RIG_FILE,
                    help='rig description YAML (default: config/rig_sim.yaml or '
                         'config/rig_real.yaml)')
    up.add_argument('--record', action='store_true', help='record every topic to an MCAP bag')
    up.add_argument('--calibration',
                    help='calibration.yaml of jamming characterize for this rig: the mode '
                         'manager uses its measured time constants, leak baselines and mu '
                         '(checked against the rig description first)')
    up.add_argument('--view', action='store_true',
                    help='also start foxglove_bridge (ws://127.0.0.1:8765) and the operator '
                         'page (http://127.0.0.1:8080/)')
    up.add_argument('--bag-dir', default='bags', help='where recordings go')
    up.add_argument('--run-dir', help='sim only: where the simulated device paths go')
    up.add_argument('--log-dir', default='log/jamming_up', help='one log file per node')
    up.add_argument('--exit-after', type=check.RUN_SECONDS, default=0.0,
                    help='stop everything after this many seconds (0: run until Ctrl-C)')

    config = sub.add_parser('config', help='check a rig description, generate parameter files',
                            description='check a rig description or generate the parameter '
                                        'file of every node from it')
    config.add_argument('action', choices=['check', 'params'])
    config.add_argument('rig', type=check.RIG_FILE, help='rig description YAML')
    config.add_argument('-o', '--out', type=check.OUTPUT_FILE,
                        help='params: write to this file (overwritten) instead of stdout')
    config.add_argument('--calibration', help='check: also validate this calibration.yaml '
                        '(jamming characterize) against the rig')
    config.set_defaults(handler=cmd_config, json=False)

    design = sub.add_parser('design', help='the laminar-jamming design tool (model predictions)',
                            add_help=False)
    design.add_argument('rest', nargs=argparse.REMAINDER)
    design.set_defaults(handler=cmd_design, json=False)

    from jamming_control.cli import bag_verbs, characterize, demo, probe, view

    demo.add_demo_parser(sub)
    characterize.add_characterize_parser(sub)
    view.add_view_parser(sub)
    probe.add_probe_parser(sub)

    bag_verbs.add_bag_parser(sub)
    bag_verbs.add_record_parser(sub)
    bag_verbs.add_replay_parser(sub)
    return parser


def _config_option(p: argparse.ArgumentParser) -> None:
    p.add_argument('--config', type=check.RIG_FILE,
                   help='rig description the names and limits are checked against (default: '
                        'config/rig_sim.yaml and config/rig_real.yaml)')


def _prog(args: argparse.Namespace) -> str:
    words = ['jamming', args.verb]
    for sub in ('bag_verb', 'record_verb'):
        if getattr(args, sub, None):
            words.append(getattr(args, sub))
    return ' '.join(words)


def _fail(args: argparse.Namespace, error: BaseException, code: int) -> int:
    print(f'{_prog(args)}: error: {cli_args.one_line(str(error))}', file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``jamming`` console script and ROS executable; returns the exit code.

    Never raises and never prints a traceback: bad input is one line and exit 2 (argparse and
    :func:`validation.check`, before the stack is contacted), an absent stack exit 3, a failed
    command exit 1, Ctrl-C 130; an error nobody anticipated is one line and exit 1.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help (0) or a one-line usage error (2)
        return done.code if isinstance(done.code, int) else EXIT_INPUT
    try:
        check.check(args)
        return int(args.handler(args))
    except ConfigError as error:
        return _fail(args, error, EXIT_INPUT)
    except StackUnreachableError as error:
        return _fail(args, error, EXIT_UNREACHABLE)
    except JammingControlError as error:
        return _fail(args, error, EXIT_FAILED)
    except KeyboardInterrupt:
        return EXIT_CANCELLED
    except OSError as error:
        return _fail(args, error, EXIT_FAILED)
    except Exception as error:  # the last resort (see jamming_sim.cli_args.report_unexpected)
        return cli_args.report_unexpected(_prog(args), error)


if __name__ == '__main__':
    raise SystemExit(main())
