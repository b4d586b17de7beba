"""The fast link (issue 13): VER? states the board's baud rate, and the host finds a board
built for 250000 or 500000 baud (board.h LK_BAUD) when it is silent at 115200."""

from __future__ import annotations

from labkit.device import Device, VirtualFirmware, VirtualSerial, _plant_for
from labkit.protocol import BAUD, BAUDS, parse_reply


class WrongRatePort(VirtualSerial):
    """A virtual port with a baud rate: at any rate but the board's, what is written never
    arrives and what is read is lost (time still runs, as on a real UART)."""

    def __init__(self, firmware, board_baud):
        super().__init__(firmware)
        self.board_baud = board_baud
        self.baudrate = BAUD

    def write(self, data):
        if self.baudrate == self.board_baud:
            return super().write(data)
        return len(data)

    def read(self, size=1):
        data = super().read(size)
        return data if self.baudrate == self.board_baud else b""


def test_ver_states_the_baud_rate():
    fw = VirtualFirmware(_plant_for(None))
    fw.receive(b"VER?\n")
    fw.advance(1)
    line = next(x for x in bytes(fw.out).decode().splitlines() if x.startswith("OK VER"))
    assert parse_reply(line.rsplit("*", 1)[0], "VER?").fields["baud"] == str(BAUD)


def test_host_finds_a_board_built_for_500000_baud():
    fw = VirtualFirmware(_plant_for(None))
    fw.baud = 500000
    port = WrongRatePort(fw, 500000)
    dev = Device(port, boot_wait=0.5, timeout=0.5)
    assert port.baudrate == 500000 and dev.info["baud"] == "500000"
    assert any("answers at 500000 baud" in m for m in dev.link_log)
    assert dev.command("PING").line.startswith("OK PING")
    dev.close()


def test_a_board_at_the_default_rate_is_not_probed():
    fw = VirtualFirmware(_plant_for(None))
    port = WrongRatePort(fw, BAUD)
    dev = Device(port, boot_wait=0.5, timeout=0.5)
    assert port.baudrate == BAUD and set(BAUDS) >= {BAUD, 250000, 500000}
    assert not any("baud" in m for m in dev.link_log)
    dev.close()
