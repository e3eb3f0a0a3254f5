"""The relay-board emulator at the byte level."""

from __future__ import annotations

from jamming_sim.emulators.numato import NumatoEmulator


def test_every_character_is_echoed_and_the_reply_ends_in_the_prompt() -> None:
    board = NumatoEmulator()
    assert board.receive(b'relay on 1\r', 0.0) == b'relay on 1\r\n\r>'
    assert board.receive(b'relay read 1\r', 0.0) == b'relay read 1\r\n\ron\n\r>'
    assert board.receive(b'relay readall\r', 0.0) == b'relay readall\r\n\r02\n\r>'


def test_partial_input_echoes_without_an_answer_until_cr() -> None:
    board = NumatoEmulator()
    assert board.receive(b'ver', 0.0) == b'ver'
    assert board.receive(b'\r', 0.0) == b'\r\n\r00000008\n\r>'
    assert board.receive(b'\r', 0.0) == b'\r\n\r>'  # a lone CR: just the prompt


def test_writeall_reset_and_gpio_work_on_their_bits() -> None:
    board = NumatoEmulator(16, gpio_count=16)
    board.receive(b'relay writeall 8001\r', 1.0)
    assert board.relay_mask == 0x8001 and board.relay(15)
    board.receive(b'reset\r', 2.0)
    assert board.relay_mask == 0
    assert board.history == [(1.0, 0x8001), (2.0, 0)]
    board.receive(b'gpio set A\r', 0.0)
    assert board.receive(b'gpio read A\r', 0.0) == b'gpio read A\r\n\r1\n\r>'


def test_relay_changes_reach_the_sim_hook() -> None:
    seen: list[tuple[float, int]] = []
    board = NumatoEmulator(on_change=lambda now, mask: seen.append((now, mask)))
    board.receive(b'relay on 3\r', 0.5)
    board.receive(b'relay on 3\r', 0.6)  # no change, no call
    assert seen == [(0.5, 0b1000)]


def test_unknown_commands_get_only_the_prompt() -> None:
    board = NumatoEmulator()
    assert board.receive(b'relay on 9\r', 0.0) == b'relay on 9\r\n\r>'  # board has relays 0-7
    assert board.relay_mask == 0
    assert board.receive(b'id get\r', 0.0) == b'id get\r\n\r00000000\n\r>'


def test_an_emulators_history_stays_bounded_in_a_long_run() -> None:
    from jamming_sim.emulators._history import append_bounded

    history: list[int] = []
    for i in range(10_001):
        append_bounded(history, i, keep=1_000)
    # Never more than 2 keep entries; the newest are always there, in order.
    assert len(history) <= 2_000
    assert history[-1] == 10_000
    assert history == list(range(history[0], 10_001))
