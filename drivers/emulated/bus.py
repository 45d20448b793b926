"""An in-memory I2C bus with smbus2.SMBus's methods, and the chip models on it."""

from __future__ import annotations

import ctypes
import errno
import os
import time

from drivers.emulated.chip import ChipModel
from drivers.emulated.clock import SimClock

__all__ = ["EmulatedBus"]

I2C_SMBUS_BLOCK_MAX = 32  # smbus2 refuses longer block transfers with ValueError
I2C_M_RD = 0x0001


def _oserror(code: int, address: int) -> OSError:
    return OSError(code, f"{os.strerror(code)} (emulated, address 0x{address:02x})")


class EmulatedBus:
    """Drop-in for `smbus2.SMBus` in tests and the daemon's simulate mode.

    Args:
        clock: the simulated clock every chip ticks on (a new `SimClock` if None).
        bus_hz: SCL frequency; each transfer advances the clock by its bits' time
            (9 bits a byte, address included). None makes transfers take no time.

    Faults: `fail(address, errno_, count)` makes the next `count` transfers to `address` raise
    OSError (121 NACK, 5 EIO, 6 ENXIO, 110 ETIMEDOUT); `detach(address)` removes a device until
    `attach(address)`; chip models add `reset()` (brown-out) and `stuck`.

    Attributes:
        transfers, bytes_moved: counters.
        cpu_ns: CPU time the calling thread spent inside this bus's methods (the emulator's own
            cost; thread CPU time, not wall time, so that it stays a share of the process's CPU
            time when the machine is busy and the thread is preempted mid-call).
    """

    def __init__(self, clock: SimClock | None = None, bus_hz: float | None = 400_000) -> None:
        self.clock = clock if clock is not None else SimClock()
        self.bus_hz = bus_hz
        self.devices: dict[int, ChipModel] = {}
        self._detached: set[int] = set()
        self._faults: dict[int, list[int]] = {}  # address -> [errno, remaining]
        self._pointer: dict[int, int] = {}
        self.transfers = 0
        self.bytes_moved = 0
        self.cpu_ns = 0
        self.closed = False

    # -- set-up and faults ----------------------------------------------------------------------

    def add(self, chip: ChipModel) -> ChipModel:
        """Put a chip model on the bus (and the chips it carries, e.g. an MPU-9250's AK8963)."""
        if chip.address in self.devices:
            raise ValueError(
                f"address 0x{chip.address:02x} is taken by {self.devices[chip.address].name}"
            )
        self.devices[chip.address] = chip
        chip.attach(self)
        for inner in getattr(chip, "inner_chips", ()):
            self.add(inner)
        return chip

    def fail(self, address: int, errno_: int = errno.EREMOTEIO, count: int = 1) -> None:
        """The next `count` transfers to `address` raise OSError(errno_)."""
        self._faults[address] = [errno_, count]

    def detach(self, address: int) -> None:
        self._detached.add(address)

    def attach(self, address: int) -> None:
        self._detached.discard(address)

    # -- internals ------------------------------------------------------------------------------

    def _chip(self, address: int) -> ChipModel:
        if self.closed:
            raise OSError(errno.EBADF, "bus is closed")
        self.transfers += 1
        fault = self._faults.get(address)
        if fault is not None:
            fault[1] -= 1
            if fault[1] <= 0:
                del self._faults[address]
            raise _oserror(fault[0], address)
        chip = self.devices.get(address)
        now = self.clock.monotonic_ns()
        if chip is None or address in self._detached or not chip.visible() or chip.busy(now):
            raise _oserror(errno.EREMOTEIO, address)  # nobody ACKs the address
        chip.advance(now)
        return chip

    def _spend(self, nbytes: int) -> None:
        self.bytes_moved += nbytes
        if self.bus_hz:
            self.clock.advance((nbytes + 1) * 9 / self.bus_hz)

    def _read(self, address: int, reg: int, n: int) -> bytes:
        chip = self._chip(address)
        data = chip.read_bytes(reg, n)
        self._spend(n + 2)
        return data

    def _write(self, address: int, reg: int, data: bytes) -> None:
        chip = self._chip(address)
        chip.write_bytes(reg, bytes(data))
        self._spend(len(data) + 1)

    # -- smbus2.SMBus's methods -----------------------------------------------------------------

    def read_byte_data(self, i2c_addr: int, register: int, force=None) -> int:
        t0 = time.thread_time_ns()
        try:
            return self._read(i2c_addr, register, 1)[0]
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        t0 = time.thread_time_ns()
        try:
            self._write(i2c_addr, register, bytes([value & 0xFF]))
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def read_word_data(self, i2c_addr: int, register: int, force=None) -> int:
        """SMBus word: the low byte comes first (the register's byte, then the next one)."""
        t0 = time.thread_time_ns()
        try:
            lo, hi = self._read(i2c_addr, register, 2)
            return lo | (hi << 8)
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def write_word_data(self, i2c_addr: int, register: int, value: int, force=None) -> None:
        t0 = time.thread_time_ns()
        try:
            self._write(i2c_addr, register, bytes([value & 0xFF, (value >> 8) & 0xFF]))
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def read_i2c_block_data(
        self, i2c_addr: int, register: int, length: int, force=None
    ) -> list[int]:
        if length > I2C_SMBUS_BLOCK_MAX:
            raise ValueError(f"Desired block length over {I2C_SMBUS_BLOCK_MAX} bytes")
        t0 = time.thread_time_ns()
        try:
            return list(self._read(i2c_addr, register, length))
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def write_i2c_block_data(self, i2c_addr: int, register: int, data, force=None) -> None:
        if len(data) > I2C_SMBUS_BLOCK_MAX:
            raise ValueError(f"Data length cannot exceed {I2C_SMBUS_BLOCK_MAX} bytes")
        t0 = time.thread_time_ns()
        try:
            self._write(i2c_addr, register, bytes(data))
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def write_byte(self, i2c_addr: int, value: int, force=None) -> None:
        """Set the register pointer (a write of the register address alone)."""
        self._chip(i2c_addr)
        self._pointer[i2c_addr] = value & 0xFF
        self._spend(1)

    def read_byte(self, i2c_addr: int, force=None) -> int:
        reg = self._pointer.get(i2c_addr, 0)
        value = self._read(i2c_addr, reg, 1)[0]
        chip = self.devices[i2c_addr]
        self._pointer[i2c_addr] = reg if reg in chip.fifo_ports else chip.next_reg(reg)
        return value

    def i2c_rdwr(self, *i2c_msgs) -> None:
        """Combined transfers (smbus2.i2c_msg): a write sets the register pointer (first byte)
        and writes the rest; a read reads from the pointer, any length."""
        t0 = time.thread_time_ns()
        try:
            for msg in i2c_msgs:
                address = msg.addr
                if msg.flags & I2C_M_RD:
                    reg = self._pointer.get(address, 0)
                    data = self._read(address, reg, msg.len)
                    ctypes.memmove(msg.buf, data, msg.len)
                    chip = self.devices[address]
                    if reg not in chip.fifo_ports:
                        self._pointer[address] = (reg + msg.len) & 0xFF
                else:
                    raw = ctypes.string_at(msg.buf, msg.len)
                    if not raw:
                        self._chip(address)
                        continue
                    self._pointer[address] = raw[0]
                    if len(raw) > 1:
                        self._write(address, raw[0], raw[1:])
                    else:
                        self._chip(address)
                        self._spend(1)
        finally:
            self.cpu_ns += time.thread_time_ns() - t0

    def close(self) -> None:
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
