"""Every verb of ``jamming`` (and of the design tool) with every class of bad input.

The contract (README, "The `jamming` CLI"): exit 0 done, 1 failed, 2 bad input, 3 stack not
reachable, 130 cancelled; an error is one line on stderr that names the argument, never a
traceback, and bad input is refused before the stack is contacted. The rows run in-process with
the stack down (this test session's own ROS domain, nothing else in it); a bad-input row that
reached the stack would take the verb's timeout and exit 3, not 2. The whole table runs once
more against the simulated stack brought up (the answers must not change, the mode manager's
state must not either, and good input must then work). Expected messages are written out by
hand from the rule each row breaks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from jamming_control.cli.main import build_parser, main

ROOT = Path(__file__).resolve().parents[3]
RIG = ROOT / 'config/rig_sim.yaml'
RIG_REAL = ROOT / 'config/rig_real.yaml'
CASE = ROOT / 'config/structures/paper_case_study.yaml'
STRIP = ROOT / 'config/structures/copy_paper_n20.yaml'
FINGER = ROOT / 'config/structures/finger.yaml'
INVERSE = ROOT / 'config/structures/inverse_example.yaml'
UNWRITABLE = '/proc/jamming-cli-test'  # no process can create anything here, root included
MCAP_MAGIC = b'\x89MCAP0\r\n'


@pytest.fixture
def places(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """The files and folders the rows refer to as {name}; the cwd is an empty tmp folder."""
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / 'folder'
    folder.mkdir()
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00\x01jamming\x80\x81')
    text = tmp_path / 'text.txt'
    text.write_text('vm\n')
    listing = tmp_path / 'list.yaml'
    listing.write_text('- 1\n- 2\n')
    bag = tmp_path / 'fake.mcap'  # passes the CLI's check (the magic), not a real bag
    bag.write_bytes(MCAP_MAGIC + b'\x00' * 32)
    existing = tmp_path / 'existing.png'
    existing.write_bytes(b'not really a png')
    return {'missing': str(tmp_path / 'missing.yaml'), 'folder': str(folder),
            'binary': str(binary), 'text': str(text), 'list': str(listing), 'bag': str(bag),
            'existing': str(existing), 'under_file': str(existing / 'sub'),
            'unwritable': UNWRITABLE, 'rig': str(RIG), 'rig_real': str(RIG_REAL),
            'case': str(CASE), 'strip': str(STRIP), 'finger': str(FINGER),
            'inverse': str(INVERSE), 'defaults': _defaults(), 'tmp': str(tmp_path)}


def _defaults() -> str:
    """The default rig descriptions outside the workspace: the installed share folder's."""
    from jamming_control.bringup.processes import package_prefix

    share = package_prefix('jamming_control') / 'share/jamming_control/config'
    return f'{share}/rig_sim.yaml, {share}/rig_real.yaml'


# (argv, exit code, the one stderr line). {name} is filled from `places`.
Row = tuple[str, int, str]

STACK_VERBS: list[Row] = [
    # status
    ('status --timeout x', 2, "jamming status: error: argument --timeout: 'x' is not a number "
                              'with a unit (e.g. 5s; units: s, ms)'),
    ('status --timeout nan', 2, "jamming status: error: argument --timeout: 'nan' is not a "
                                'number with a unit (e.g. 5s; units: s, ms)'),
    ('status --timeout 1e999', 2, "jamming status: error: argument --timeout: '1e999' is not "
                                  'finite'),
    ('status --timeout -1', 2, "jamming status: error: argument --timeout: must be positive, "
                               "got '-1'"),
    ('status --timeout 0', 2, "jamming status: error: argument --timeout: must be positive, "
                              "got '0'"),
    ('status --timeout 1e9', 2, 'jamming status: error: argument --timeout: must lie in '
                                "(0, 86400], got '1e9'"),
    ('status --wait -1', 2, "jamming status: error: argument --wait: must be positive, "
                            "got '-1'"),
    # jam / unjam
    ('jam --vacuum abc', 2, "jamming jam: error: argument --vacuum: 'abc' is not a number with "
                            'a unit (e.g. 85kPa; units: Pa, kPa, MPa, bar, mbar, psi, psig)'),
    ('jam --vacuum nankPa', 2, "jamming jam: error: argument --vacuum: 'nankPa' is not a number "
                               'with a unit (e.g. 85kPa; units: Pa, kPa, MPa, bar, mbar, psi, '
                               'psig)'),
    ('jam --vacuum 1e999kPa', 2, "jamming jam: error: argument --vacuum: '1e999kPa' is not "
                                 'finite'),
    ('jam --vacuum -85kPa', 2, "jamming jam: error: argument --vacuum: must be positive, "
                               "got '-85kPa'"),
    ('jam --vacuum 0kPa', 2, "jamming jam: error: argument --vacuum: must be positive, "
                             "got '0kPa'"),
    ('jam --vacuum 1e6kPa', 2, 'jamming jam: error: argument --vacuum: must lie in (0kPa, '
                               "101.325kPa], got '1e6kPa'"),
    ('jam --vacuum 85', 2, "jamming jam: error: argument --vacuum: '85' has no unit; write it "
                           'with one of: Pa, kPa, MPa, bar, mbar, psi, psig (e.g. 85kPa)'),
    ('jam --vacuum 85furlong', 2, "jamming jam: error: argument --vacuum: unknown unit "
                                  "'furlong' in '85furlong'; use one of: Pa, kPa, MPa, bar, "
                                  'mbar, psi, psig'),
    ('jam --vacuum 99kPa', 2, 'jamming jam: error: argument --vacuum: a vacuum of 99kPa is '
                              'beyond the rig limit of 95kPa (safety.vacuum_limit_pa of '
                              '{defaults})'),
    ('jam thumb', 2, "jamming jam: error: argument fingers: unknown finger 'thumb'; the rig "
                     'description ({defaults}) has left, right (give another with --config)'),
    ('jam left thumb --config {rig}', 2, "jamming jam: error: argument fingers: unknown finger "
                                         "'thumb'; the rig description ({rig}) has left, right "
                                         '(give another with --config)'),
    ('jam --tolerance 0kPa', 2, "jamming jam: error: argument --tolerance: must be positive, "
                                "got '0kPa'"),
    ('jam --goal-timeout -5s', 2, 'jamming jam: error: argument --goal-timeout: must be '
                                  "positive, got '-5s'"),
    ('jam --config {missing}', 2, 'jamming jam: error: argument --config: rig description '
                                  '{missing} does not exist'),
    ('jam --config {folder}', 2, 'jamming jam: error: argument --config: rig description '
                                 '{folder} is a directory, not a file'),
    ('jam --config {binary}', 2, 'jamming jam: error: argument --config: rig description '
                                 '{binary} is not UTF-8 text (byte 0 is 0xff; a binary file?)'),
    ('jam --config {list}', 2, 'jamming jam: error: argument --config: {list}: <top level>: '
                               'expected a mapping, got [1, 2]'),
    ('unjam thumb', 2, "jamming unjam: error: argument fingers: unknown finger 'thumb'; the rig "
                       'description ({defaults}) has left, right (give another with --config)'),
    ('unjam --tolerance -1kPa', 2, 'jamming unjam: error: argument --tolerance: must be '
                                   "positive, got '-1kPa'"),
    # lock / unlock
    ('lock --actuator -16kPa', 2, 'jamming lock: error: argument --actuator: must be positive, '
                                  "got '-16kPa'"),
    ('lock --actuator 1MPa', 2, 'jamming lock: error: argument --actuator: 1000kPa is beyond '
                                'the rig limit of 30kPa (safety.pressure_limit_pa of '
                                '{defaults})'),
    ('lock --actuator 1e300kPa', 2, 'jamming lock: error: argument --actuator: must lie in '
                                    "(0kPa, 1000kPa], got '1e300kPa'"),
    ('lock --settle 0s', 2, "jamming lock: error: argument --settle: must be positive, "
                            "got '0s'"),
    ('lock --vacuum 200kPa', 2, 'jamming lock: error: argument --vacuum: must lie in (0kPa, '
                                "101.325kPa], got '200kPa'"),
    ('unlock --timeout -1', 2, "jamming unlock: error: argument --timeout: must be positive, "
                               "got '-1'"),
    # grasp / release
    ('grasp pinch --tension -5N', 2, 'jamming grasp: error: argument --tension: must be '
                                     "positive, got '-5N'"),
    ('grasp pinch --tension 5', 2, "jamming grasp: error: argument --tension: '5' has no unit; "
                                   'write it with one of: N (e.g. 15N)'),
    ('grasp pinch --tension 0N', 2, 'jamming grasp: error: argument --tension: must be '
                                    "positive, got '0N'"),
    ('grasp pinch --tension 1e300N', 2, 'jamming grasp: error: argument --tension: must lie in '
                                        "(0N, 10000N], got '1e300N'"),
    ('grasp pinch --tension 500N', 2, 'jamming grasp: error: argument --tension: 500N is beyond '
                                      'the rig limit of 40N (fingers.*.max_tension_n of '
                                      '{defaults})'),
    ('grasp wrap --max-travel -30mm', 2, 'jamming grasp: error: argument --max-travel: must be '
                                         "positive, got '-30mm'"),
    ('grasp squeeze', 2, "jamming grasp: error: argument kind: invalid choice: 'squeeze' "
                         "(choose from 'pinch', 'wrap')"),
    ('grasp pinch thumb', 2, "jamming grasp: error: argument fingers: unknown finger 'thumb'; "
                             'the rig description ({defaults}) has left, right (give another '
                             'with --config)'),
    ('release --timeout inf', 2, "jamming release: error: argument --timeout: 'inf' is not a "
                                 'number with a unit (e.g. 5s; units: s, ms)'),
    # stiffness
    ('stiffness -0.006Nm2', 2, "jamming stiffness: error: argument value: must be positive, "
                               "got '-0.006Nm2'"),
    ('stiffness 0Nm2', 2, "jamming stiffness: error: argument value: must be positive, "
                          "got '0Nm2'"),
    ('stiffness nanNm2', 2, "jamming stiffness: error: argument value: 'nanNm2' is not a "
                            'number with a unit (e.g. 0.006Nm2; units: Nm2, Nm^2, N*m^2, Nmm2)'),
    ('stiffness 0.006Nm2 --finger thumb', 2, "jamming stiffness: error: argument --finger: "
                                             "unknown finger 'thumb'; the rig description "
                                             '({defaults}) has left, right (give another with '
                                             '--config)'),
    # set-pressure / valve
    ('set-pressure nozzle 16kPa', 2, "jamming set-pressure: error: argument line: unknown line "
                                     "'nozzle'; the rig description ({defaults}) has "
                                     'finger_left, finger_right, lock, actuator (give another '
                                     'with --config)'),
    ('set-pressure actuator 16', 2, "jamming set-pressure: error: argument PRESSURE: '16' has "
                                    'no unit; write it with one of: Pa, kPa, MPa, bar, mbar, '
                                    'psi, psig (e.g. 85kPa)'),
    ('set-pressure actuator -1e999kPa', 2, 'jamming set-pressure: error: argument PRESSURE: '
                                           "'-1e999kPa' is not finite"),
    ('set-pressure actuator 1e300kPa', 2, 'jamming set-pressure: error: argument PRESSURE: '
                                          '1e+300kPa gauge is outside [0kPa, 30kPa] (line '
                                          "actuator: its regulator's range_pa within the safety "
                                          'limits of {defaults})'),
    ('set-pressure actuator -16kPa', 2, 'jamming set-pressure: error: argument PRESSURE: '
                                        '-16kPa gauge is outside [0kPa, 30kPa] (line actuator: '
                                        "its regulator's range_pa within the safety limits of "
                                        '{defaults})'),
    ('set-pressure lock 16kPa', 2, 'jamming set-pressure: error: argument PRESSURE: 16kPa gauge '
                                   "is outside [-95kPa, 0kPa] (line lock: its regulator's "
                                   'range_pa within the safety limits of {defaults})'),
    ('set-pressure lock -200kPa', 2, 'jamming set-pressure: error: argument PRESSURE: -200kPa '
                                     'gauge is outside [-95kPa, 0kPa] (line lock: its '
                                     "regulator's range_pa within the safety limits of "
                                     '{defaults})'),
    ('set-pressure lock vacuum -85kPa', 2, 'jamming set-pressure: error: argument PRESSURE: '
                                           "vacuum must be positive, got '-85kPa'"),
    ('set-pressure lock vacuum', 2, 'jamming set-pressure: error: argument PRESSURE: write a '
                                    'gauge pressure like 16kPa or -20kPa, or "vacuum 85kPa"'),
    ('set-pressure lock 16kPa 17kPa', 2, 'jamming set-pressure: error: argument PRESSURE: '
                                         'write a gauge pressure like 16kPa or -20kPa, or '
                                         '"vacuum 85kPa"'),
    ('valve nozzle vent', 2, "jamming valve: error: argument line: unknown line 'nozzle'; the "
                             'rig description ({defaults}) has finger_left, finger_right, lock, '
                             'actuator (give another with --config)'),
    ('valve actuator open', 2, "jamming valve: error: argument state: invalid choice: 'open' "
                               "(choose from 'pressurize', 'hold', 'vent')"),
    ('valve actuator vent --config {text}', 2, 'jamming valve: error: argument --config: '
                                               "{text}: <top level>: expected a mapping, got "
                                               "'vm'"),
    ('estop --timeout 0', 2, "jamming estop: error: argument --timeout: must be positive, "
                             "got '0'"),
    ('reset --timeout -1', 2, "jamming reset: error: argument --timeout: must be positive, "
                              "got '-1'"),
    # echo
    ('echo bad!topic', 2, "jamming echo: error: argument topic: 'bad!topic' is not a ROS topic "
                          'name (Invalid topic name: topic name must not contain characters '
                          "other than alphanumerics, '_', '~', '{{', or '}}': 'bad!topic' ^)"),
    ('echo /grasper_state --count 0', 2, 'jamming echo: error: argument --count: must lie in '
                                         '[1, 1000000], got 0'),
    ('echo /grasper_state --count -1', 2, 'jamming echo: error: argument --count: must lie in '
                                          '[1, 1000000], got -1'),
    ('echo /grasper_state --count 1.5', 2, 'jamming echo: error: argument --count: must be a '
                                           'whole number, got 1.5'),
    ('echo /grasper_state --wait nan', 2, "jamming echo: error: argument --wait: 'nan' is not a "
                                          'number with a unit (e.g. 5s; units: s, ms)'),
    ('echo /x --type nosuchpkg/msg/X', 2, "jamming echo: error: argument --type: interface type "
                                          "'nosuchpkg/msg/X' is not installed: No module named "
                                          "'nosuchpkg'"),
    ('echo /x --type a/b/c/d', 2, "jamming echo: error: argument --type: interface type "
                                  "'a/b/c/d' is not of the form pkg/msg/Type"),
    # record (services of the recorder)
    ('record start --timeout -1', 2, 'jamming record start: error: argument --timeout: must lie '
                                     'in (0, 86400], got -1.0'),
    ('record stop --timeout nan', 2, 'jamming record stop: error: argument --timeout: must be '
                                     'a finite number, got nan'),
    ('record split --timeout 0', 2, 'jamming record split: error: argument --timeout: must lie '
                                    'in (0, 86400], got 0.0'),
    ('record start --topics bad!topic', 2, "jamming record start: error: argument --topics: "
                                           "'bad!topic' is not a ROS topic name (Invalid topic "
                                           'name: topic name must not contain characters other '
                                           "than alphanumerics, '_', '~', '{{', or '}}': "
                                           "'bad!topic' ^)"),
    ('record start --regex [', 2, "jamming record start: error: argument --regex: '[' is not a "
                                  'regular expression (unterminated character set at position '
                                  '0)'),
]

OFFLINE_VERBS: list[Row] = [
    # up
    ('up --config {missing}', 2, 'jamming up: error: argument --config: rig description '
                                 '{missing} does not exist'),
    ('up --config {folder}', 2, 'jamming up: error: argument --config: rig description {folder} '
                                'is a directory, not a file'),
    ('up --config {binary}', 2, 'jamming up: error: argument --config: rig description {binary} '
                                'is not UTF-8 text (byte 0 is 0xff; a binary file?)'),
    ('up --config {text}', 2, "jamming up: error: argument --config: {text}: <top level>: "
                              "expected a mapping, got 'vm'"),
    ('up --sim --config {rig_real}', 2, 'jamming up: error: argument --config: {rig_real}: '
                                        '--sim needs a rig description with a sim section'),
    ('up --exit-after -1', 2, "jamming up: error: argument --exit-after: must not be negative, "
                              "got '-1'"),
    ('up --exit-after 1e999s', 2, "jamming up: error: argument --exit-after: '1e999s' is not "
                                  'finite'),
    ('up --part laptop', 2, "jamming up: error: argument --part: invalid choice: 'laptop' "
                            "(choose from 'all', 'rig', 'supervisor')"),
    ('up --log-dir {existing}', 2, 'jamming up: error: argument --log-dir: output folder '
                                   '{existing} exists and is a file, not a directory'),
    ('up --log-dir {unwritable}/logs', 2, 'jamming up: error: argument --log-dir: output folder '
                                          '{unwritable}/logs: cannot write in /proc (No such '
                                          'file or directory)'),
    ('up --record --bag-dir {under_file}', 2, 'jamming up: error: argument --bag-dir: output '
                                              'folder {under_file}: {existing} is a file, not a '
                                              'directory'),
    ('up --sim --run-dir {existing}', 2, 'jamming up: error: argument --run-dir: output folder '
                                         '{existing} exists and is a file, not a directory'),
    # config
    ('config check {missing}', 2, 'jamming config: error: argument rig: rig description '
                                  '{missing} does not exist'),
    ('config check {folder}', 2, 'jamming config: error: argument rig: rig description '
                                 '{folder} is a directory, not a file'),
    ('config check {binary}', 2, 'jamming config: error: argument rig: rig description '
                                 '{binary} is not UTF-8 text (byte 0 is 0xff; a binary file?)'),
    ('config check {list}', 2, 'jamming config: error: argument rig: {list}: <top level>: '
                               'expected a mapping, got [1, 2]'),
    ('config params {rig} -o {folder}', 2, 'jamming config: error: argument -o/--out: output '
                                           'file {folder} is a directory; give a file name'),
    ('config params {rig} -o {unwritable}/p.yaml', 2, 'jamming config: error: argument '
                                                      '-o/--out: output file {unwritable}/'
                                                      'p.yaml: cannot write in /proc (No such '
                                                      'file or directory)'),
    ('config params {rig} -o /proc/nope.yaml', 2, 'jamming config: error: argument -o/--out: '
                                                  'output file /proc/nope.yaml: cannot write in '
                                                  '/proc (No such file or directory)'),
    ('config params {rig} -o {under_file}', 2, 'jamming config: error: argument -o/--out: '
                                               'output file {under_file}: {existing} is a file, '
                                               'not a directory'),
    ('config lint {rig}', 2, "jamming config: error: argument action: invalid choice: 'lint' "
                             "(choose from 'check', 'params')"),
    # demo
    ('demo --out {existing}', 2, 'jamming demo: error: argument --out: output folder {existing} '
                                 'exists and is a file, not a directory'),
    ('demo --out {unwritable}/demo', 2, 'jamming demo: error: argument --out: output folder '
                                        '{unwritable}/demo: cannot write in /proc (No such file '
                                        'or directory)'),
    ('demo --config {binary}', 2, 'jamming demo: error: argument --config: rig description '
                                  '{binary} is not UTF-8 text (byte 0 is 0xff; a binary file?)'),
    ('demo --run-dir {under_file}', 2, 'jamming demo: error: argument --run-dir: output folder '
                                       '{under_file}: {existing} is a file, not a directory'),
    # bag
    ('bag info {missing}', 2, 'jamming bag info: error: argument path: {missing} does not '
                              'exist'),
    ('bag info {folder}', 2, 'jamming bag info: error: argument path: {folder} holds no '
                             'metadata.yaml and no .mcap file: not a bag'),
    ('bag info {binary}', 2, 'jamming bag info: error: argument path: {binary} is not an MCAP '
                             'file: it starts with ff fe 00 01 6a 61 6d 6d (unrecognised data), '
                             'not the MCAP magic 89 4d 43 41 50 30 0d 0a: not a bag'),
    ('bag info {text}', 2, 'jamming bag info: error: argument path: {text} is not an MCAP file: '
                           'it starts with 76 6d 0a (text), not the MCAP magic 89 4d 43 41 50 '
                           '30 0d 0a: not a bag'),
    ('bag export /dev/null --out {tmp}/csv', 2, 'jamming bag export: error: argument path: '
                                                '/dev/null is not a regular file or directory: '
                                                'not a bag'),
    ('bag export {bag} --out {existing}', 2, 'jamming bag export: error: argument --out: output '
                                             'folder {existing} exists and is a file, not a '
                                             'directory'),
    ('bag export {bag} --out {unwritable}/csv', 2, 'jamming bag export: error: argument --out: '
                                                   'output folder {unwritable}/csv: cannot '
                                                   'write in /proc (No such file or directory)'),
    ('bag plot {bag} --out {folder}', 2, 'jamming bag plot: error: argument --out: plot file '
                                         '{folder} must end in .png or .pdf or .svg'),
    ('bag plot {bag} --out {tmp}/plot.txt', 2, 'jamming bag plot: error: argument --out: plot '
                                               'file {tmp}/plot.txt must end in .png or .pdf '
                                               'or .svg'),
    ('bag plot {bag} --out {unwritable}/p.png', 2, 'jamming bag plot: error: argument --out: '
                                                   'plot file {unwritable}/p.png: cannot write '
                                                   'in /proc (No such file or directory)'),
    ('bag recover {bag} --out {existing}', 2, 'jamming bag recover: error: argument --out: '
                                              'recovered copy {existing} already exists; '
                                              'choose a new name'),
    ('bag recover {missing}', 2, 'jamming bag recover: error: argument path: {missing} does '
                                 'not exist'),
    # replay (the player's own parameter ranges)
    ('replay {missing}', 2, 'jamming replay: error: argument path: {missing} does not exist'),
    ('replay {folder}', 2, 'jamming replay: error: argument path: {folder} holds no '
                           'metadata.yaml and no .mcap file: not a bag'),
    ('replay {bag} --rate 0', 2, 'jamming replay: error: argument --rate: must lie in '
                                 '[0.001, 1000], got 0.0'),
    ('replay {bag} --rate -1', 2, 'jamming replay: error: argument --rate: must lie in '
                                  '[0.001, 1000], got -1.0'),
    ('replay {bag} --rate nan', 2, 'jamming replay: error: argument --rate: must be a finite '
                                   'number, got nan'),
    ('replay {bag} --rate abc', 2, "jamming replay: error: argument --rate: invalid float "
                                   "value: 'abc'"),
    ('replay {bag} --rate 1e9', 2, 'jamming replay: error: argument --rate: must lie in '
                                   '[0.001, 1000], got 1000000000.0'),
    ('replay {bag} --start-offset -1', 2, 'jamming replay: error: argument --start-offset: must '
                                          'lie in [0, 1e+09], got -1.0'),
    ('replay {bag} --duration inf', 2, 'jamming replay: error: argument --duration: must be a '
                                       'finite number, got inf'),
    ('replay {bag} --delay 1e5', 2, 'jamming replay: error: argument --delay: must lie in '
                                    '[0, 3600], got 100000.0'),
    ('replay {bag} --remap /a', 2, "jamming replay: error: argument --remap: remap entry '/a' is "
                                   "not of the form '/from:=/to'"),
    ('replay {bag} --allow (', 2, "jamming replay: error: argument --allow: '(' is not a "
                                  'regular expression (missing ), unterminated subpattern at '
                                  'position 0)'),
    ('config check {rig} --calibration {binary}', 2, 'jamming config: error: argument '
                                                     '--calibration: calibration file {binary} '
                                                     'is not UTF-8 text (byte 0 is 0xff; a '
                                                     'binary file?)'),
    ('up --calibration {binary}', 2, 'jamming up: error: argument --calibration: calibration '
                                     'file {binary} is not UTF-8 text (byte 0 is 0xff; a binary '
                                     'file?)'),
    # characterize (measures the rig)
    ('characterize --lines nozzle', 2, "jamming characterize: error: argument --lines: unknown "
                                       "line 'nozzle'; the rig description ({defaults}) has "
                                       'finger_left, finger_right, lock, actuator (give another '
                                       'with --config)'),
    ('characterize --fingers thumb --config {rig}', 2, 'jamming characterize: error: argument '
                                                       "--fingers: unknown finger 'thumb'; the "
                                                       'rig description ({rig}) has left, right '
                                                       '(give another with --config)'),
    ('characterize --out {existing}', 2, 'jamming characterize: error: argument --out: output '
                                         'folder {existing} exists and is a file, not a '
                                         'directory'),
    ('characterize --config {folder}', 2, 'jamming characterize: error: argument --config: rig '
                                          'description {folder} is a directory, not a file'),
    # view (the operator page)
    ('view --port 0', 2, 'jamming view: error: argument --port: a TCP port is 1 to 65535, got 0'),
    ('view --port 70000', 2, 'jamming view: error: argument --port: a TCP port is 1 to 65535, '
                             'got 70000'),
    ('view --bridge-port 8080', 2, 'jamming view: error: argument --bridge-port: the page '
                                   'already uses port 8080'),
    ('view --port x', 2, "jamming view: error: argument --port: invalid int value: 'x'"),
    ('view --exit-after -1', 2, 'jamming view: error: argument --exit-after: must lie in '
                                '[0, 1e+07], got -1.0'),
    ('view --log-dir {existing}', 2, 'jamming view: error: argument --log-dir: output folder '
                                     '{existing} exists and is a file, not a directory'),
    # probe (the devices, directly)
    ('probe --config {binary}', 2, 'jamming probe: error: argument --config: rig description '
                                   '{binary} is not UTF-8 text (byte 0 is 0xff; a binary '
                                   'file?)'),
    ('probe --write {folder}', 2, 'jamming probe: error: argument --write: rig description '
                                  '{folder} must end in .yaml or .yml'),
    ('probe --write {unwritable}/rig.yaml', 2, 'jamming probe: error: argument --write: rig '
                                               'description {unwritable}/rig.yaml: cannot write '
                                               'in /proc (No such file or directory)'),
    ('probe --listen 0', 2, 'jamming probe: error: argument --listen: must lie in (0, 60], '
                            'got 0.0'),
    ('probe --listen nan', 2, 'jamming probe: error: argument --listen: must be a finite '
                              'number, got nan'),
    ('probe --ports {missing}', 2, 'jamming probe: error: argument --ports: {missing} does not '
                                   'exist'),
    # the verb itself
    ('levitate', 2, "jamming: error: argument VERB: invalid choice: 'levitate' (choose from "
                    "'status', 'jam', 'unjam', 'lock', 'unlock', 'grasp', 'release', "
                    "'stiffness', 'set-pressure', 'valve', 'estop', 'reset', 'echo', 'up', "
                    "'config', 'design', 'demo', 'characterize', 'view', 'probe', 'bag', "
                    "'record', 'replay')"),
]

DESIGN = 'jamming design predict: error: argument'
DESIGN_VERBS: list[Row] = [
    ('design predict --structure {case} --thickness abc', 2,
     f'{DESIGN} --thickness: must be a number, got abc'),
    ('design predict --structure {case} --thickness nan', 2,
     f'{DESIGN} --thickness: must be a finite number, got nan'),
    ('design predict --structure {case} --thickness inf', 2,
     f'{DESIGN} --thickness: must be a finite number, got inf'),
    ('design predict --structure {case} --thickness -1e-4', 2,
     f'{DESIGN} --thickness: must lie in [1e-09, 100] m, got -1e-4'),
    ('design predict --structure {case} --thickness 0', 2,
     f'{DESIGN} --thickness: must lie in [1e-09, 100] m, got 0'),
    ('design predict --structure {case} --thickness 1e200', 2,
     f'{DESIGN} --thickness: must lie in [1e-09, 100] m, got 1e200'),
    ('design predict --structure {case} --length 1e-200', 2,
     f'{DESIGN} --length: must lie in [1e-09, 100] m, got 1e-200'),
    ('design predict --structure {case} --modulus 1e999', 2,
     f'{DESIGN} --modulus: must be a finite number, got 1e999'),
    ('design predict --structure {case} --load 1 -3', 2,
     f'{DESIGN} --load: must lie in [0, 1e+09] N/m or N, got -3'),
    ('design predict --structure {strip} --layers 0', 2,
     f'{DESIGN} --layers: must lie in [1, 10000], got 0'),
    ('design predict --structure {strip} --layers 2.5', 2,
     f'{DESIGN} --layers: must be a whole number, got 2.5'),
    ('design predict --structure {missing}', 2,
     f'{DESIGN} --structure: structure file {{missing}} does not exist'),
    ('design predict --structure {folder}', 2,
     f'{DESIGN} --structure: structure file {{folder}} is a directory, not a file'),
    ('design predict --structure {binary}', 2,
     f'{DESIGN} --structure: structure file {{binary}} is not UTF-8 text (byte 0 is 0xff; a '
     'binary file?)'),
    ('design predict --structure {list}', 2,
     'error: structure file {list} must hold a mapping of keys to values.'),
    ('design plot --structure {case} --out {existing}', 2,
     'jamming design plot: error: argument --out: output folder {existing} exists and is a '
     'file, not a directory'),
    ('design plot --structure {case} --out {unwritable}/plots', 2,
     'jamming design plot: error: argument --out: output folder {unwritable}/plots: cannot '
     'write in /proc (No such file or directory)'),
    ('design finger --structure {binary}', 2,
     'jamming design finger: error: argument --structure: structure file {binary} is not UTF-8 '
     'text (byte 0 is 0xff; a binary file?)'),
    ('design finger --structure {finger} --moment nan', 2,
     'jamming design finger: error: argument --moment: must be a finite number, got nan'),
    ('design finger --structure {finger} --tension -5', 2,
     'jamming design finger: error: argument --tension: must lie in [0, 100000] N, got -5'),
    ('design finger --structure {finger} --out {under_file}', 2,
     'jamming design finger: error: argument --out: output folder {under_file}: {existing} is '
     'a file, not a directory'),
    ('design inverse --structure {inverse} --span 1e200', 2,
     'jamming design inverse: error: argument --span: must lie in [1e-09, 100] m, got 1e200'),
    ('design inverse --structure {inverse} --max-layers 1e9', 2,
     'jamming design inverse: error: argument --max-layers: must be a whole number, got 1e9'),
    ('design inverse --structure {inverse} --max-layers 100000', 2,
     'jamming design inverse: error: argument --max-layers: must lie in [2, 1000], got 100000'),
    ('design inverse --structure {inverse} --show 0', 2,
     'jamming design inverse: error: argument --show: must lie in [1, 100000], got 0'),
    ('design inverse --structure {inverse} --min-slip-load -5', 2,
     'jamming design inverse: error: argument --min-slip-load: must lie in (0, 1e+12] N, '
     'got -5'),
    ('design stiffness-set --layers 0', 2,
     'jamming design stiffness-set: error: argument --layers: must lie in [1, 10000], got 0'),
    ('design stiffness-set --layers 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17', 2,
     'error: --layers takes at most 16 structures (the set has 2^structures states), got 17.'),
    ('design stiffness-set --layers 2 --layer-stiffness -1', 2,
     'jamming design stiffness-set: error: argument --layer-stiffness: must lie in (0, 1e+15], '
     'got -1'),
    ('design reproduce --out {unwritable}/model', 2,
     'jamming design reproduce: error: argument --out: output folder {unwritable}/model: cannot '
     'write in /proc (No such file or directory)'),
    ('design reproduce --out {existing}', 2,
     'jamming design reproduce: error: argument --out: output folder {existing} exists and is '
     'a file, not a directory'),
    ('design levitate', 2,
     "jamming design: error: argument command: invalid choice: 'levitate' (choose from "
     "'predict', 'plot', 'finger', 'inverse', 'stiffness-set', 'reproduce')"),
]

ROWS = STACK_VERBS + OFFLINE_VERBS + DESIGN_VERBS


def _fill(text: str, places: dict[str, str]) -> str:
    return text.format(**places)


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize(('argv', 'code', 'message'), ROWS, ids=[row[0] for row in ROWS])
def test_bad_input_is_one_line_naming_the_argument_and_exit_2(
    argv: str, code: int, message: str, places: dict[str, str],
    capsys: pytest.CaptureFixture[str]
) -> None:
    words = [_fill(word, places) for word in argv.split(' ')]
    before = sorted(Path(places['tmp']).rglob('*'))
    got, out, err = run(words, capsys)
    assert sorted(Path(places['tmp']).rglob('*')) == before  # refused: nothing written
    assert 'Traceback' not in err
    assert err == _fill(message, places) + '\n'
    assert got == code
    assert out == ''


def _verbs(parser: argparse.ArgumentParser, prefix: str = '') -> set[str]:
    """Every leaf verb of a parser (``bag info``, ``record start``, ``status``, ...)."""
    found: set[str] = set()
    for action in parser._actions:  # argparse keeps its subparsers only here
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                leaves = _verbs(sub, f'{prefix}{name} ')
                found |= leaves or {f'{prefix}{name}'}
    return found


def test_the_table_covers_every_verb_and_every_design_subcommand() -> None:
    from jamming_sim.design_cli import build_parser as design_parser

    covered = {' '.join(row[0].split(' ')[:2]) for row in ROWS} | {
        row[0].split(' ')[0] for row in ROWS}
    verbs = _verbs(build_parser()) - {'design'}
    verbs |= {f'design {name}' for name in _verbs(design_parser())}
    assert sorted(verbs - covered) == []


# --------------------------------------------------------------------------------------------
# with the stack down, good input reaches for the stack and says so: exit 3, one line

UNREACHABLE: list[Row] = [
    ('status --wait 0.3', 3, 'jamming status: error: no grasper_state received within 0.3 s: '
                             'is the stack up? (jamming up --sim)'),
    ('valve actuator vent --timeout 0.3', 3, 'jamming valve: error: service set_line_valve is '
                                             'not available (is the stack up? try: jamming up)'),
    ('set-pressure lock vacuum 85kPa --timeout 0.3', 3,
     'jamming set-pressure: error: service set_line_pressure is not available (is the stack '
     'up? try: jamming up)'),
    ('set-pressure lock -16kPa --timeout 0.3', 3,
     'jamming set-pressure: error: service set_line_pressure is not available (is the stack '
     'up? try: jamming up)'),
    ('estop --timeout 0.3', 3, 'jamming estop: error: service estop is not available (is the '
                               'stack up? try: jamming up)'),
    ('echo /grasper_state --type jamming_interfaces/msg/GrasperState --wait 0.3', 3,
     'jamming echo: error: no message on /grasper_state within 0.3 s'),
    ('record stop --timeout 0.3', 3, 'jamming record stop: error: service /recorder/stop is not '
                                     'available after 0.3 s: is the recorder running? (ros2 run '
                                     'jamming_control recorder)'),
]


@pytest.mark.ros
@pytest.mark.parametrize(('argv', 'code', 'message'), UNREACHABLE,
                         ids=[row[0] for row in UNREACHABLE])
def test_good_input_with_the_stack_down_is_exit_3_in_one_line(
    argv: str, code: int, message: str, places: dict[str, str],
    capsys: pytest.CaptureFixture[str]
) -> None:
    got, out, err = run(argv.split(' '), capsys)
    assert (got, err, out) == (code, message + '\n', '')


def test_a_negative_value_after_a_space_is_the_option_value_as_with_an_equals_sign(
    capsys: pytest.CaptureFixture[str]
) -> None:
    spaced = run(['grasp', 'pinch', '--tension', '-5N'], capsys)
    joined = run(['grasp', 'pinch', '--tension=-5N'], capsys)
    assert spaced == joined == (2, '', "jamming grasp: error: argument --tension: must be "
                                       "positive, got '-5N'\n")


def test_help_still_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['grasp', '--help']) == 0
    assert '--tension' in capsys.readouterr().out
    assert main(['design', 'predict', '--help']) == 0
    assert 'thickness of one layer h [m], in [1e-09, 100] m' in capsys.readouterr().out


def test_the_unexpected_is_one_line_too_and_the_traceback_is_opt_in(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from jamming_control.cli import main as cli

    def broken(_args: argparse.Namespace) -> int:
        raise RuntimeError('boom\nsecond line')

    monkeypatch.setattr(cli, 'cmd_release', broken)
    monkeypatch.delenv('JAMMING_TRACEBACK', raising=False)
    assert cli.main(['release']) == 1
    assert capsys.readouterr().err == (
        'jamming release: internal error: RuntimeError: boom second line (a bug: please report '
        'it; JAMMING_TRACEBACK=1 shows the traceback)\n')
    monkeypatch.setenv('JAMMING_TRACEBACK', '1')
    with pytest.raises(RuntimeError, match='boom'):
        cli.main(['release'])



@pytest.mark.ros
@pytest.mark.slow
def test_with_the_stack_up_the_table_answers_the_same_and_good_input_works(
    places: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from system_stack import system_stack

    with system_stack(tmp_path / 'stack') as stack:
        capsys.readouterr()  # the bring-up's own lines
        before = stack.mode()
        problems = []
        for argv, code, message in ROWS:
            words = [_fill(word, places) for word in argv.split(' ')]
            got, out, err = run(words, capsys)
            if (got, out, err) != (code, '', _fill(message, places) + '\n'):
                problems.append((argv, got, err))
        assert problems == []
        assert stack.mode() == before  # nothing reached the mode manager

        got, out, err = run(['valve', 'actuator', 'vent', '--config', str(RIG)], capsys)
        assert (got, err) == (0, '')
        assert out.startswith('ok: ')
        got, out, err = run(['status', '--wait', '10'], capsys)
        assert (got, err) == (0, '')
        assert out.startswith('mode      ')
        got, out, err = run(['echo', '/grasper_state', '--count', '1', '--wait', '10', '--json'],
                            capsys)
        assert (got, err) == (0, '')
        assert '"mode_name"' in out


def test_ctrl_c_is_exit_130_without_a_traceback_in_both_tools(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from jamming_control.cli import main as cli

    from jamming_sim import design_cli

    def interrupted(_args: argparse.Namespace) -> object:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, 'cmd_release', interrupted)
    assert cli.main(['release']) == 130
    monkeypatch.setattr(design_cli, '_cmd_stiffness_set', interrupted)
    assert design_cli.main(['stiffness-set', '--layers', '2']) == 130
    assert capsys.readouterr().err == ''
