"""What every emulated chip shares: a register file, a FIFO, an ODR tick engine fed by a Motion,
start-up and reset delays, and the faults a test can switch on."""

from __future__ import annotations

import numpy as np

from drivers.emulated.motion import Motion

__all__ = ["ChipModel", "to_raw"]


def to_raw(x: np.ndarray, lsb_per_unit: float) -> np.ndarray:
    """Quantise to int16 counts with saturation, as an ADC with that sensitivity does."""
    return np.clip(np.rint(x * lsb_per_unit), -32768, 32767).astype(np.int16)


class ChipModel:
    """Base of the register-level models.

    Subclasses define `name`, `default_address`, `reset_values()` (256 bytes), `fifo_ports`,
    `period_ns()` (None while no sample clock runs), `on_samples(...)`, and hooks for special
    registers (`read_reg`, `write_reg`).

    Args:
        motion: what the chip measures (sensor frame). Default: still and level.
        address: I2C address, default the chip's.
        clock_error: the chip's oscillator error, e.g. 0.01 runs the ODR 1 % fast.
    """

    name = "?"
    default_address = 0x00
    fifo_ports: frozenset[int] = frozenset()
    fifo_capacity = 0  # bytes

    def __init__(
        self, motion: Motion | None = None, address: int | None = None, clock_error: float = 0.0
    ) -> None:
        self.motion = motion if motion is not None else Motion.still()
        self.address = self.default_address if address is None else address
        self.clock_error = clock_error
        self.bus = None
        self.stuck = False  # fault: the output freezes at its last values
        self.fifo = bytearray()
        self.regs = bytearray(256)
        self._busy_until_ns = -1
        self._ready_ns = 0
        self._next_tick: float | None = None
        self._period: float | None = None
        self._last_values: tuple | None = None
        self.samples_made = 0
        self.resets = 0
        self.tick_log: list[np.ndarray] | None = None  # set to [] to record every tick time (ns)

    # -- life ---------------------------------------------------------------------------------

    def attach(self, bus) -> None:
        self.bus = bus
        self.power_on()

    def now_ns(self) -> int:
        return self.bus.clock.monotonic_ns() if self.bus is not None else 0

    def power_on(self) -> None:
        """Power-on reset: registers to their reset values, FIFO empty, sample clock stopped."""
        self.regs = bytearray(self.reset_values())
        self.fifo.clear()
        self._next_tick = None
        self._period = None
        self.resets += 1
        self.on_reset()

    def reset(self) -> None:
        """Fault: the chip browns out and comes back with its reset values (mid-run)."""
        self.power_on()

    def busy_for(self, seconds: float) -> None:
        """NACK every transfer for `seconds` (during a soft reset)."""
        self._busy_until_ns = self.now_ns() + round(seconds * 1e9)

    def busy(self, now_ns: int) -> bool:
        return now_ns < self._busy_until_ns

    def ready_after(self, seconds: float) -> None:
        """No samples until `seconds` from now (a sensor's start-up time)."""
        self._ready_ns = self.now_ns() + round(seconds * 1e9)
        self._next_tick = None

    def visible(self) -> bool:
        """False while the chip cannot be reached on the bus (e.g. behind a closed bypass)."""
        return True

    # -- sample engine --------------------------------------------------------------------------

    def advance(self, now_ns: int) -> None:
        """Make every sample whose tick is due by `now_ns`."""
        period = self.period_ns()
        if period is None:
            self._next_tick = None
            return
        period = period / (1.0 + self.clock_error)
        if self._period != period:
            self._period = period
            self._next_tick = None
        if self._next_tick is None:
            self._next_tick = max(float(now_ns), float(self._ready_ns)) + period
        if now_ns < self._next_tick:
            return
        k = int((now_ns - self._next_tick) // period) + 1
        first = self._next_tick
        self._next_tick = first + k * period
        # More ticks than the FIFO can hold need not all be made: a stop-on-full FIFO keeps
        # the first, an overwriting one the last (the data registers show the last either way).
        cap = self.fifo_capacity + 2  # a packet has at least one byte
        last_tick = first + period * (k - 1)
        if k > cap and self.overwrites():
            first, k = first + period * (k - cap), cap
        self._emit(first + period * np.arange(min(k, cap)))
        if k > cap:
            self._update_registers_at(last_tick)

    def output_delay_s(self) -> float:
        """How far the outputs lag the motion (the chip's low-pass filter delay), s."""
        return 0.0

    def _emit(self, times: np.ndarray) -> None:
        gyr, acc, mag, temp = self.motion.sample(times * 1e-9 - self.output_delay_s())
        if self.stuck and self._last_values is not None:
            g, a, m, t = self._last_values
            gyr = np.broadcast_to(g, gyr.shape)
            acc = np.broadcast_to(a, acc.shape)
            mag = np.broadcast_to(m, mag.shape)
            temp = np.broadcast_to(t, temp.shape)
        self._last_values = (gyr[-1].copy(), acc[-1].copy(), mag[-1].copy(), float(temp[-1]))
        self.samples_made += times.shape[0]
        if self.tick_log is not None:
            self.tick_log.append(times.copy())
        self.on_samples(times, gyr, acc, mag, temp)

    def _update_registers_at(self, t_ns: float) -> None:
        gyr, acc, mag, temp = self.motion.sample(np.array([t_ns * 1e-9 - self.output_delay_s()]))
        self.on_data_registers(gyr[0], acc[0], mag[0], float(temp[0]))

    # -- FIFO helpers ---------------------------------------------------------------------------

    def push(self, data: bytes, unit: int) -> bool:
        """Append whole `unit`-byte packets; on full, drop the oldest or refuse the newest.

        Returns True if anything was lost.
        """
        room = self.fifo_capacity - len(self.fifo)
        if len(data) <= room:
            self.fifo += data
            return False
        if self.overwrites():
            self.fifo += data
            excess = len(self.fifo) - self.fifo_capacity
            excess = -(-excess // unit) * unit  # whole packets
            del self.fifo[:excess]
        else:
            keep = (room // unit) * unit
            self.fifo += data[:keep]
        return True

    def pop(self, n: int, empty_byte: int = 0x00) -> bytes:
        out = bytes(self.fifo[:n])
        del self.fifo[:n]
        if len(out) < n:
            out += bytes([empty_byte]) * (n - len(out))
        return out

    # -- register access (the bus calls these) --------------------------------------------------

    def read_bytes(self, reg: int, n: int) -> bytes:
        if reg in self.fifo_ports:
            return self.read_fifo(reg, n)
        out = bytearray(n)
        for i in range(n):
            out[i] = self.read_reg(reg) & 0xFF
            reg = self.next_reg(reg)
        return bytes(out)

    def write_bytes(self, reg: int, data: bytes) -> None:
        for b in data:
            self.write_reg(reg, b)
            reg = self.next_reg(reg)

    def next_reg(self, reg: int) -> int:
        return (reg + 1) & 0xFF

    # -- hooks ----------------------------------------------------------------------------------

    def reset_values(self) -> bytes:
        return bytes(256)

    def on_reset(self) -> None:
        pass

    def overwrites(self) -> bool:
        """True if a full FIFO drops its oldest data (else it refuses new data)."""
        return True

    def period_ns(self) -> float | None:
        return None

    def on_samples(self, times_ns, gyr, acc, mag, temp) -> None:
        pass

    def on_data_registers(self, gyr, acc, mag, temp) -> None:
        pass

    def read_fifo(self, reg: int, n: int) -> bytes:
        return self.pop(n)

    def read_reg(self, reg: int) -> int:
        return self.regs[reg]

    def write_reg(self, reg: int, value: int) -> None:
        self.regs[reg] = value
