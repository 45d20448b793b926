"""The emulated bus behaves like smbus2.SMBus on a real adapter."""

import errno

import numpy as np
import pytest
from smbus2 import i2c_msg

from drivers.emulated import EmulatedBus, ICM42688Model, MPU6050Model, SimClock


def test_block_limit_word_order_and_rdwr():
    with EmulatedBus() as bus:
        bus.add(MPU6050Model())
        assert bus.read_byte_data(0x68, 0x75) == 0x68
        bus.write_byte_data(0x68, 0x19, 0x07)
        bus.write_byte_data(0x68, 0x1A, 0x03)
        assert bus.read_i2c_block_data(0x68, 0x19, 2) == [0x07, 0x03]
        assert bus.read_word_data(0x68, 0x19) == 0x0307  # SMBus words: low byte first
        with pytest.raises(ValueError, match="32"):
            bus.read_i2c_block_data(0x68, 0x00, 33)
        with pytest.raises(ValueError, match="32"):
            bus.write_i2c_block_data(0x68, 0x00, [0] * 33)
        w, r = i2c_msg.write(0x68, [0x19]), i2c_msg.read(0x68, 2)
        bus.i2c_rdwr(w, r)
        assert list(r) == [0x07, 0x03]
        bus.write_byte(0x68, 0x75)
        assert bus.read_byte(0x68) == 0x68
    with pytest.raises(OSError):
        bus.read_byte_data(0x68, 0x75)


def test_absent_device_nacks_and_faults_come_in_bursts():
    bus = EmulatedBus()
    bus.add(MPU6050Model())
    with pytest.raises(OSError) as e:
        bus.read_byte_data(0x50, 0x00)
    assert e.value.errno == errno.EREMOTEIO
    bus.fail(0x68, errno.EIO, count=2)
    for _ in range(2):
        with pytest.raises(OSError) as e:
            bus.read_byte_data(0x68, 0x75)
        assert e.value.errno == errno.EIO
    assert bus.read_byte_data(0x68, 0x75) == 0x68
    bus.detach(0x68)
    with pytest.raises(OSError):
        bus.read_byte_data(0x68, 0x75)
    bus.attach(0x68)
    assert bus.read_byte_data(0x68, 0x75) == 0x68
    with pytest.raises(ValueError, match="taken"):
        bus.add(ICM42688Model())


def test_soft_reset_nacks_for_its_duration_and_transfers_take_bus_time():
    clock = SimClock()
    bus = EmulatedBus(clock, bus_hz=100_000)
    bus.add(MPU6050Model())
    t0 = clock.monotonic_ns()
    bus.read_byte_data(0x68, 0x75)
    # address + register + data, 9 bits each, at 100 kHz: a few hundred µs
    assert 100_000 < clock.monotonic_ns() - t0 < 1_000_000
    bus.write_byte_data(0x68, 0x6B, 0x80)  # DEVICE_RESET
    with pytest.raises(OSError):
        bus.read_byte_data(0x68, 0x75)
    clock.advance(0.1)
    assert bus.read_byte_data(0x68, 0x6B) == 0x40  # back asleep, as at power-on


def test_mpu_fifo_port_does_not_auto_increment_and_int_status_clears_on_read():
    bus = EmulatedBus(bus_hz=None)
    chip = bus.add(MPU6050Model())
    bus.write_byte_data(0x68, 0x6B, 0x01)
    bus.write_byte_data(0x68, 0x1A, 0x01)  # 1 kHz
    bus.write_byte_data(0x68, 0x23, 0x08)  # accel only: 6-byte packets
    bus.write_byte_data(0x68, 0x6A, 0x40)
    bus.clock.advance(0.3)  # past the 30 ms start-up; 1024 / 6 packets fill in 171 ms
    status = bus.read_byte_data(0x68, 0x3A)
    assert status & 0x10  # FIFO_OFLOW_INT
    assert bus.read_byte_data(0x68, 0x3A) & 0x10 == 0  # read-to-clear
    hi, lo = bus.read_i2c_block_data(0x68, 0x72, 2)
    assert (hi << 8 | lo) == len(chip.fifo) > 1000
    r = i2c_msg.read(0x68, 600)
    bus.i2c_rdwr(i2c_msg.write(0x68, [0x74]), r)
    assert len(bytes(r)) == 600
    hi, lo = bus.read_i2c_block_data(0x68, 0x72, 2)
    assert (hi << 8 | lo) == len(chip.fifo) < 500


def test_cpu_ns_counts_cpu_time_not_time_the_thread_waited():
    """`cpu_ns` is the emulator's share of the daemon's CPU (`orient status`): time the thread
    spends off the CPU inside a transfer (preempted on a busy machine; here a sleep) is not in it,
    so the share cannot exceed the process's own CPU time."""
    import time

    class Slow(MPU6050Model):
        def read_bytes(self, reg, n):
            time.sleep(0.05)
            return super().read_bytes(reg, n)

    with EmulatedBus() as bus:
        bus.add(Slow())
        cpu0, wall0 = time.process_time_ns(), time.monotonic_ns()
        for _ in range(4):
            bus.read_byte_data(0x68, 0x75)
        cpu, wall = time.process_time_ns() - cpu0, time.monotonic_ns() - wall0
    assert wall >= 0.2e9  # four sleeps of 50 ms happened inside the transfers
    assert bus.cpu_ns <= cpu  # within the process's own CPU time
    assert bus.cpu_ns < 0.02e9  # (with wall time it would be >= 0.2 s)


@pytest.mark.parametrize("wrap", [True, False])
def test_motion_samples_as_numpy_interp_per_column(wrap):
    # numpy's own interpolation is the oracle, column by column, inside the table, at its knots,
    # and past both ends (held, or wrapped round)
    from drivers.emulated.motion import Motion

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.001, 0.01, 200))
    gyr, acc, mag = (rng.normal(size=(200, 3)) for _ in range(3))
    m = Motion(t, gyr, acc, mag, temp_c=rng.normal(25, 1, 200), wrap=wrap)
    times = np.concatenate([t[:5], rng.uniform(t[0] - 0.5, t[-1] + 0.5, 300), [t[-1], t[0]]])
    got = np.hstack([m.sample(times)[k].reshape(len(times), -1) for k in range(4)])
    tt = t[0] + np.mod(times - t[0], t[-1] - t[0]) if wrap else times
    table = np.hstack([gyr, acc, mag, m.temp_c[:, None]])
    want = np.stack([np.interp(tt, t, table[:, j]) for j in range(10)], axis=1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
