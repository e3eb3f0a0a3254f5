"""``emulate`` run as a separate process: it prints the pty path and a client can use it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import serial

import jamming_sim


def test_the_cli_serves_a_regulator_on_a_symlinked_pty(tmp_path: Path) -> None:
    link = tmp_path / 'alicat'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(Path(jamming_sim.__file__).parent.parent), env.get('PYTHONPATH', '')])
    proc = subprocess.Popen(
        [sys.executable, '-m', 'jamming_sim.emulators.cli', 'alicat', '--link', str(link),
         '--baud', '115200'], stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == f'alicat {link}'
        with serial.Serial(str(link), timeout=1.0) as port:
            port.write(b'A\r')
            assert port.read_until(b'\r') == b'A +000.00 +000.00\r'
    finally:
        proc.terminate()
        assert proc.wait(timeout=5) == 0
        if proc.stdout is not None:
            proc.stdout.close()
    assert not link.exists()
