"""Numato relay-board codec against literal command and reply bytes."""

from __future__ import annotations

import pytest
from jamming_control.devices import numato_codec as codec
from jamming_control.errors import ConfigError, ProtocolError


def test_relay_commands_have_their_literal_text() -> None:
    assert codec.encode(codec.relay_on(0, 8)) == b'relay on 0\r'
    assert codec.encode(codec.relay_off(7, 8)) == b'relay off 7\r'
    assert codec.relay_read(3, 8) == 'relay read 3'
    assert codec.encode(codec.relay_readall()) == b'relay readall\r'
    assert codec.gpio_set(2, 8) == 'gpio set 2'
    assert codec.gpio_clear(2, 8) == 'gpio clear 2'
    assert codec.gpio_read(2, 8) == 'gpio read 2'


def test_channels_beyond_nine_are_letters() -> None:
    assert codec.relay_on(10, 16) == 'relay on A'
    assert codec.relay_on(15, 16) == 'relay on F'


def test_writeall_masks_use_one_hex_digit_per_four_relays() -> None:
    assert codec.relay_writeall(0x05, 8) == 'relay writeall 05'
    assert codec.relay_writeall(0x8001, 16) == 'relay writeall 8001'


def test_a_channel_outside_the_board_is_refused() -> None:
    with pytest.raises(ConfigError, match=r'numato channel 8 outside \[0, 8\)'):
        codec.relay_on(8, 8)
    with pytest.raises(ConfigError, match='has bits beyond 8 relays'):
        codec.relay_writeall(0x100, 8)


def test_a_reply_is_echo_value_and_prompt() -> None:
    reply = codec.parse_reply('relay read 3', b'relay read 3\r\n\roff\n\r>')
    assert reply == codec.Reply('relay read 3', 'off')
    assert codec.parse_on_off(reply.value, 'relay read 3') is False
    assert codec.parse_reply('relay on 1', b'relay on 1\r\n\r>').value == ''


def test_the_echo_of_a_clearing_cr_before_the_reply_is_ignored() -> None:
    assert codec.parse_reply('ver', b'\r\n\r>ver\r\n\r00000008\n\r>'[4:]).value == '00000008'
    assert codec.parse_reply('ver', b'\n\rver\r\n\r00000008\n\r>').value == '00000008'


def test_readall_decodes_a_hex_mask() -> None:
    assert codec.parse_mask('0a', 8, 'relay readall') == 0b1010


@pytest.mark.parametrize(
    ('command', 'raw', 'message'),
    [
        ('relay read 3', b'relay read 3\r\n\roff\n\r', 'does not end in the prompt'),
        ('relay read 3', b'relay read 4\r\n\roff\n\r>', 'does not match command'),
        ('relay read 3', b'relay read 3\r\n\ron\n\roff\n\r>', 'several value lines'),
        ('ver', b'ver\r\n\r\xff\n\r>', 'not ASCII'),
    ],
)
def test_malformed_replies_raise_protocol_errors(command: str, raw: bytes, message: str) -> None:
    with pytest.raises(ProtocolError, match=message):
        codec.parse_reply(command, raw)


def test_garbage_values_raise_protocol_errors() -> None:
    with pytest.raises(ProtocolError, match="'maybe' to 'relay read 1' is neither"):
        codec.parse_on_off('maybe', 'relay read 1')
    with pytest.raises(ProtocolError, match="'zz' to 'relay readall' is not a hex mask"):
        codec.parse_mask('zz', 8, 'relay readall')
    with pytest.raises(ProtocolError, match='has bits beyond 8 relays'):
        codec.parse_mask('100', 8, 'relay readall')


def test_an_adc_read_is_spelled_with_the_channel_token() -> None:
    assert codec.adc_read(3, 8) == 'adc read 3'
    assert codec.adc_read(10, 16) == 'adc read A'


def test_adc_counts_decode_as_integers_up_to_1023() -> None:
    assert codec.parse_adc('0', 'adc read 0') == 0
    assert codec.parse_adc('1023', 'adc read 0') == 1023


@pytest.mark.parametrize('value', ['1024', '-1', '5.0', 'on', ''])
def test_anything_else_is_not_an_adc_count(value: str) -> None:
    with pytest.raises(ProtocolError, match=r'is not a 10-bit ADC count'):
        codec.parse_adc(value, 'adc read 0')
