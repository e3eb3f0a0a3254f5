"""The simulated rig: the paper's analytic model behind byte-level device emulators (no ROS).

* :mod:`.pneumatics`: regulators (first order, slew limit, supply limits), solenoid valves
  (switching delay), chambers (volume, conductances, leak);
* :mod:`.actuator`: the shape-lock bending actuator (hold within the pre-slip moment, arc R^2);
* :mod:`.fingers`: turnbuckle -> cable -> end moment -> curvature and shape, motor load torque;
* :mod:`.contact`: planar ball / cylinder contact, grasp holding force (dislodging test);
* :mod:`.rig`: composition, fixed-step integration, seeded determinism;
* :mod:`.devices`: emulators on ptys with symlinks in the run directory, wired to the physics;
* :mod:`.faults`: fault injection.

Typical use::

    rig = Rig(load_rig_description('config/rig_sim.yaml'))
    with DeviceBridge(rig, '/tmp/jamming_sim') as devices:
        while running:
            devices.sync(); rig.step(); faults.tick(rig.time_s)
"""

from __future__ import annotations

from jamming_sim.rig.actuator import ActuatorParams, ShapeLockActuator, arc_points, arc_r2
from jamming_sim.rig.contact import ContactState, Grasp, GraspParams
from jamming_sim.rig.devices import DeviceBridge
from jamming_sim.rig.faults import FAULTS, FaultInjector
from jamming_sim.rig.fingers import FingerBody, FingerParams
from jamming_sim.rig.pneumatics import PneumaticParams, Pneumatics
from jamming_sim.rig.rig import FingerTruth, Rig, RigPhysics, RigSnapshot

__all__ = [
    'FAULTS',
    'ActuatorParams',
    'ContactState',
    'DeviceBridge',
    'FaultInjector',
    'FingerBody',
    'FingerParams',
    'FingerTruth',
    'Grasp',
    'GraspParams',
    'PneumaticParams',
    'Pneumatics',
    'Rig',
    'RigPhysics',
    'RigSnapshot',
    'ShapeLockActuator',
    'arc_points',
    'arc_r2',
]
