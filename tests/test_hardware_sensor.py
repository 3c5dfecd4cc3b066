"""SerialSensorLink reading an EmulatedArduino through a pty, device-time mapping, port errors."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.errors import HardwareError
from hapticli.hardware.bno055_frame import RawRegisters
from hapticli.hardware.clock import ScaledClock
from hapticli.hardware.sample_clock import DeviceClockFit, DeviceTime
from hapticli.hardware.sensor import SerialSensorLink
from hapticli.sim.emulated_arduino import EmulatedArduino


def _source(t: float) -> RawRegisters:
    """Registers that encode the time, so a test can check each sample against its stamp."""
    ms = int(t * 1000) % 30000
    return RawRegisters(
        quaternion=(16384, 0, 0, 0),
        linear_acceleration=(ms % 1000, 0, -ms % 1000),
        gravity=(0, 0, 981),
        gyro=(32, 0, -32),
        calibration=0xFF,
    )


@pytest.fixture
def device():
    clock = ScaledClock(2.0, start=1000.0)
    arduino = EmulatedArduino(_source, clock).start()
    link = SerialSensorLink(arduino.port, 1_000_000, clock)
    yield arduino, link, clock
    link.close()
    arduino.close()


def _read_until(link, n):
    samples = []
    for _ in range(200):
        samples += link.read(timeout=0.05)
        if len(samples) >= n:
            return samples
    raise AssertionError(f"only {len(samples)} samples")


def test_reads_emulated_arduino_through_pty(device):
    _, link, clock = device
    samples = _read_until(link, 40)
    seqs = [s.seq for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    s = samples[-1]
    np.testing.assert_allclose(s.orientation, [0, 0, 0, 1])
    np.testing.assert_allclose(s.gravity, [0, 0, 9.81])
    np.testing.assert_allclose(s.angular_velocity, np.radians([2.0, 0.0, -2.0]))
    np.testing.assert_array_equal(s.calibration, [3, 3, 3, 3])
    # the device time field and the registers come from the same emulated instant: constant difference
    stamped_ms = np.array([round(x.linear_acceleration[0] * 100) for x in samples])
    device_ms = np.array([x.device_time_us / 1000 for x in samples])
    lag = (device_ms - stamped_ms) % 1000
    assert np.ptp(np.minimum(lag, 1000 - lag)) <= 1.0 + 1e-9 or np.ptp(lag) <= 1.0 + 1e-9
    # mapped onto the session clock from the lower envelope of arrival delays: never in the future
    now = clock.now()
    assert all(x.t <= now for x in samples)
    assert link.stats.lost == 0 and link.stats.crc_errors == 0


def test_injected_faults_are_counted(device):
    arduino, link, _ = device
    _read_until(link, 5)
    arduino.drop_next(3)
    _read_until(link, 5)
    arduino.corrupt_next(1)
    arduino.inject_garbage(b"\x13\x37garbage\x00\x01\x02")
    samples = _read_until(link, 5)
    stats = link.stats
    assert stats.crc_errors == 1
    assert stats.lost == 4  # 3 dropped + the one whose CRC failed
    assert len(samples) >= 5


def test_cable_pulled_mid_run_raises_but_keeps_samples(device):
    arduino, link, _ = device
    samples = _read_until(link, 10)
    arduino.unplug()
    with pytest.raises(HardwareError, match="connection lost"):
        for _ in range(100):
            samples += link.read(timeout=0.05)
    assert len(samples) >= 10 and all(s.seq >= 0 for s in samples)


def test_nonexistent_port_is_a_one_line_hardware_error():
    with pytest.raises(HardwareError, match="/dev/nonexistent-hapticli") as info:
        SerialSensorLink("/dev/nonexistent-hapticli", 115200, ScaledClock(1.0))
    assert "\n" not in str(info.value)


def test_busy_port_is_a_hardware_error(device):
    arduino, _, clock = device
    with pytest.raises(HardwareError, match="cannot open"):
        SerialSensorLink(arduino.port, 1_000_000, clock)


def test_clock_fit_recovers_offset_and_drift_under_latency_jitter():
    rng = np.random.default_rng(7)
    fit = DeviceClockFit()
    offset, drift = 1.7e9, 80e-6  # host = device * (1 + drift) + offset
    device_s = np.arange(0, 60, 0.01)
    host = device_s * (1 + drift) + offset
    fastest = 0.0005  # the smallest USB latency: indistinguishable from offset, so it stays in the estimate
    arrival = host + fastest + rng.exponential(0.004, device_s.size)  # latency is only ever added
    errors = []
    for d, h, a in zip(device_s, host, arrival, strict=True):
        fit.observe(d, a)
        errors.append(fit.to_session(d) - (h + fastest))
    errors = np.abs(errors[-1000:])
    assert errors.max() < 0.0005  # within 0.5 ms over the last 10 s, against 4 ms mean jitter
    naive = np.abs(arrival - host - fastest)[-1000:]
    assert errors.mean() < naive.mean() / 4


def test_device_time_unwraps_u32_microseconds():
    device = DeviceTime()
    assert device.seconds(0xFFFFFF00) == pytest.approx(0xFFFFFF00 * 1e-6)
    assert device.seconds(0x100) == pytest.approx((2**32 + 0x100) * 1e-6)
    assert device.seconds(0xFF) == pytest.approx((2**32 + 0xFF) * 1e-6)  # a small step back is no wrap
    assert device.seconds(0x80000200) == pytest.approx((2**32 + 0x80000200) * 1e-6)


def test_clock_fit_stays_put_on_a_loaded_host():
    """Under load whole seconds of frames arrive late; the mapping must not follow them (bounded drift)."""
    rng = np.random.default_rng(9)
    fit = DeviceClockFit()
    device_s = np.arange(0, 40, 0.01)
    host = device_s + 500.0  # same clock (a simulated bench): drift 0
    late = rng.exponential(0.004, device_s.size)
    late[(device_s % 10) > 6] += rng.uniform(0.05, 0.4)  # 4 s of every 10: the host is busy, every frame late
    errors = []
    for d, h, extra in zip(device_s, host, late, strict=True):
        fit.observe(d, h + extra)
        errors.append(fit.to_session(d) - h)
    errors = np.abs(errors[200:])
    assert errors.max() < 0.01  # 10 ms, against 50-400 ms of added delay
    assert abs(fit._drift) <= DeviceClockFit.MAX_DRIFT
