"""Same seed and commands give an identical run; the seed reaches the sensor noise."""

from __future__ import annotations

from pathlib import Path

from jamming_sim.rig import FaultInjector, Rig
from jamming_sim.rig_description import load_rig_description

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'rig_sim.yaml'


def scripted_run(seed: int) -> list[tuple[float, ...]]:
    rig = Rig(load_rig_description(CONFIG), seed=seed, rate_hz=200.0)
    faults = FaultInjector(rig)
    faults.apply('vacuum_regulator', 'noise', 300.0)
    faults.apply('finger_right', 'leak', 1e-7)
    rig.command_regulator('vacuum_regulator', -85_000.0)
    rig.command_line('finger_left', True, False)
    rig.command_line('finger_right', True, False)
    trace = []
    for i in range(600):
        if i == 200:
            rig.command_line('finger_right', False, False)
        rig.set_cable_travel('left', 1e-5 * i)
        rig.step()
        if i % 50 == 0:
            s = rig.snapshot()
            trace.append((rig.regulator_reading('vacuum_regulator'), *s.chamber_gauge_pa,
                          s.fingers[0].tension_n, s.fingers[0].contact_force_n,
                          s.grasp.holding_force_n, s.actuator_bend_angle_rad))
    return trace


def test_the_same_seed_and_commands_give_an_identical_run() -> None:
    assert scripted_run(7) == scripted_run(7)


def test_a_different_seed_changes_only_the_noisy_reading() -> None:
    a, b = scripted_run(7), scripted_run(8)
    assert [row[0] for row in a] != [row[0] for row in b]
    assert [row[1:] for row in a] == [row[1:] for row in b]
