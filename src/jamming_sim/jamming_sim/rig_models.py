"""Model objects for the parts a rig description names (shared by the simulator and the stack).

A finger in the rig description is its jamming structure (stacks of strips with gaps) on a
substrate; :func:`finger_model` turns it into the model library's :class:`Finger`. The finger's
length and width follow from the structure (stacks x strip length + gaps, strip width). The
substrate is PDMS (Sylgard 184, as in the paper); when the description gives no substrate
bending stiffness, its thickness follows the paper's sizing rule (substrate EI = geometric mean
of the structure's jammed and unjammed EI).
"""

from __future__ import annotations

from jamming_sim.model.finger import (
    Finger,
    JamStack,
    evenly_spaced_stacks,
    substrate_thickness_for_geometric_mean,
)
from jamming_sim.model.materials import SYLGARD_184, Material
from jamming_sim.rig_description import FingerSpec, JammingStructureSpec


def structure_material(structure: JammingStructureSpec) -> Material:
    """The strips' material (modulus Pa, Poisson's ratio, friction coefficient)."""
    return Material(structure.youngs_modulus_pa, structure.poisson_ratio,
                    structure.friction_coefficient)


def finger_model(spec: FingerSpec, cable_arm_m: float = 2.5e-3) -> Finger:
    """The model library's finger for a finger of the rig description (SI units).

    :raises ModelInputError: the geometry is non-physical (e.g. the gaps leave no stack length).
    """
    jam = spec.jamming
    length = jam.stacks * jam.strip_length_m + (jam.stacks - 1) * jam.gap_m
    material = structure_material(jam)
    stacks: tuple[JamStack, ...] = evenly_spaced_stacks(
        length, jam.stacks, jam.gap_m, jam.n_layers, jam.strip_thickness_m, material)
    width = jam.strip_width_m
    jammed = material.modulus * width * (jam.n_layers * jam.strip_thickness_m) ** 3 / 12.0
    unjammed = jammed / jam.n_layers**2
    if spec.substrate_bending_stiffness_nm2 is None:
        thickness = substrate_thickness_for_geometric_mean(
            width, SYLGARD_184.modulus, jammed, unjammed)
    else:  # E b t^3 / 12 = EI
        thickness = (12.0 * spec.substrate_bending_stiffness_nm2
                     / (SYLGARD_184.modulus * width)) ** (1.0 / 3.0)
    return Finger(length=length, width=width, substrate_thickness=thickness, stacks=stacks,
                  substrate=SYLGARD_184, cable_arm=cable_arm_m)
