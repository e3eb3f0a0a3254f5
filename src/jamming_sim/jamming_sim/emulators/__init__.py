"""Byte-level device emulators (Alicat regulator, Numato relay board, ODrive CAN + SLCAN).

No ROS import. Serve them on pseudo-terminals with :class:`PtyServer`, or put the ODrive
emulator on a python-can bus with :class:`CanBusRunner`.
"""

from __future__ import annotations

from jamming_sim.emulators.alicat import AlicatEmulator, AlicatState
from jamming_sim.emulators.numato import NumatoEmulator
from jamming_sim.emulators.odrive import AxisSim, CanBusRunner, ODriveEmulator
from jamming_sim.emulators.pty_server import ByteDevice, PtyServer
from jamming_sim.emulators.slcan import SlcanAdapter

__all__ = [
    'AlicatEmulator',
    'AlicatState',
    'AxisSim',
    'ByteDevice',
    'CanBusRunner',
    'NumatoEmulator',
    'ODriveEmulator',
    'PtyServer',
    'SlcanAdapter',
]
