"""The BNO055 model: register scalings, the unknown yaw of its earth frame, noise statistics, seeding."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from hapticli.config.arm import load_arm
from hapticli.hardware.bno055_frame import (
    RawRegisters,
    acceleration_ms2,
    angular_velocity_rads,
    calibration_levels,
    quaternion_xyzw,
)
from hapticli.sim.config import load_sim_config
from hapticli.sim.sensor_model import GRAVITY, Bno055Model, _int16
from hapticli.sim.world import PadState, World

QUIET = {"orientation_noise_deg": 0.0, "accel_noise": 0.0, "gyro_noise_dps": 0.0, "warmup_s": 0.0}


def pad(t: float, R: np.ndarray, accel=(0.0, 0.0, 0.0)) -> PadState:
    return PadState(
        t=t,
        tip_R=R,
        tip_position=np.zeros(3),
        R_sensor=R,
        position=np.zeros(3),
        linear_acceleration=np.asarray(accel, dtype=float),
        in_contact=False,
        bend=np.zeros(3),
        clamped=False,
        on_edge=False,
        compression=0.0,
        contact_point=None,
        contact_normal=None,
    )


def model(seed: int = 0, **sensor) -> Bno055Model:
    cfg = load_sim_config(None, seed, {"sensor": sensor} if sensor else None)
    return Bno055Model(cfg.sensor, cfg.rng())


def test_registers_follow_the_datasheet_scalings_and_the_yaw_offset():
    m = model(**QUIET, yaw_offset_deg=37.0)
    R = Rotation.from_euler("xyz", [0.3, -0.5, 1.1])
    a_base = np.array([1.0, -2.0, 3.0])
    regs = m.registers(pad(0.0, R.as_matrix(), a_base))
    assert isinstance(regs, RawRegisters)
    measured = Rotation.from_quat(quaternion_xyzw(regs))
    # measured = Rz(37 deg) * true, to the 2^-14 quantisation
    offset = measured * R.inv()
    np.testing.assert_allclose(offset.as_rotvec(), [0.0, 0.0, np.radians(37.0)], atol=3e-4)
    assert regs.quaternion[0] >= 0  # w first, canonical sign
    body = R.inv().apply(a_base)
    assert regs.linear_acceleration == tuple(int(v) for v in np.round(body * 100.0))
    np.testing.assert_allclose(acceleration_ms2(regs.gravity), R.inv().apply([0.0, 0.0, GRAVITY]), atol=0.006)
    assert calibration_levels(regs.calibration).tolist() == [3, 3, 3, 3] and regs.calibration == 0xFF


def test_the_yaw_offset_is_configurable():
    R = np.eye(3)
    for yaw in (-120.0, 0.0, 37.0):
        q = quaternion_xyzw(model(**QUIET, yaw_offset_deg=yaw).registers(pad(0.0, R)))
        assert Rotation.from_quat(q).as_rotvec()[2] == pytest.approx(np.radians(yaw), abs=3e-4)


def test_gyro_is_the_orientation_rate_in_the_body_frame():
    m = model(**QUIET)
    w_body = np.array([0.4, -0.2, 0.9])  # rad/s
    R0 = Rotation.from_euler("xyz", [0.2, 0.1, -0.3])
    regs = [m.registers(pad(k * 0.01, (R0 * Rotation.from_rotvec(w_body * k * 0.01)).as_matrix())) for k in range(5)]
    for r in regs[1:]:
        np.testing.assert_allclose(angular_velocity_rads(r.gyro), w_body, atol=np.radians(1 / 16))
    assert regs[1].gyro == tuple(int(v) for v in np.round(np.degrees(w_body) * 16.0))


def test_calibration_climbs_during_the_warm_up():
    m = model(warmup_s=1.0)
    levels = [calibration_levels(m.registers(pad(t, np.eye(3))).calibration).tolist() for t in (0.0, 0.25, 0.6, 1.0)]
    assert levels[0] == [0, 0, 0, 0]
    assert levels[1][1] == 3 and levels[1][0] < 3  # gyro first, sys not yet
    assert levels[2][1:3] == [3, 3] and levels[2][0] < 3
    assert levels[3] == [3, 3, 3, 3]


def test_noise_statistics_match_the_configuration():
    m = model(
        seed=11,
        orientation_noise_deg=1.0,
        orientation_noise_tau_s=0.5,
        accel_noise=0.05,
        gyro_noise_dps=0.1,
        yaw_offset_deg=0.0,
    )
    n = 10000
    R = np.eye(3)
    out = [m.output(pad(k * 0.01, R)) for k in range(n)]
    err = Rotation.from_quat(np.array([o.orientation for o in out])).as_rotvec()  # true orientation: identity
    rms = np.degrees(np.sqrt(np.mean(np.sum(err**2, axis=1))))
    assert rms == pytest.approx(1.0, rel=0.15)
    x = err[:, 0] - err[:, 0].mean()
    lag1 = np.dot(x[:-1], x[1:]) / np.dot(x, x)
    assert lag1 > 0.95  # slowly varying, as fusion output is (white noise would give ~0)
    acc = np.array([o.linear_acceleration for o in out])
    np.testing.assert_allclose(acc.std(axis=0), 0.05, rtol=0.05)
    np.testing.assert_allclose(acc.mean(axis=0), 0.0, atol=0.003)
    gyro = np.degrees(np.array([o.angular_velocity for o in out[1:]]))
    np.testing.assert_allclose(gyro.std(axis=0), 0.1, rtol=0.05)


def test_same_seed_same_registers_other_seed_other_registers():
    def run(seed: int) -> list[RawRegisters]:
        m = model(seed=seed)
        return [m.registers(pad(k * 0.01, Rotation.from_rotvec([0.0, 0.01 * k, 0.0]).as_matrix())) for k in range(50)]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_a_world_state_in_free_air_reads_as_the_fingertip_orientation():
    arm = load_arm("planar4")
    sim = load_sim_config(None, 0, {"sensor": QUIET | {"yaw_offset_deg": 0.0}})
    world = World(arm, sim, sim.rng())
    state = world.step(0.0, np.array([0.4, 0.3, 0.2, 0.1]))
    regs = Bno055Model(sim.sensor, sim.rng()).registers(state)
    R_tip = state.tip_R  # free air: the sensor hangs in its neutral pose, body = fingertip
    measured = Rotation.from_quat(quaternion_xyzw(regs))
    assert (measured * Rotation.from_matrix(R_tip).inv()).magnitude() < 3e-4


def test_a_seeded_bench_repeats_itself_exactly():
    """World (true arm's link errors) and BNO055 model from one seed: the same registers, sample by
    sample, for the same joint motion; another seed gives other registers."""
    arm = load_arm("planar4")

    def run(seed: int) -> list[RawRegisters]:
        sim = load_sim_config(None, seed)
        rng_world, rng_sensor = sim.rng().spawn(2)
        world, m = World(arm, sim, rng_world), Bno055Model(sim.sensor, rng_sensor)
        qs = np.linspace([1.0, -0.9, -0.5, 1.9], [1.2, -1.0, -0.4, 1.8], 60)
        return [m.registers(world.step(k * 0.01, q)) for k, q in enumerate(qs)]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_register_rounding_is_round_half_even_saturating_and_refuses_nan():
    values = np.array([0.5, 1.5, -0.5, -1.5, 2.4999, 32767.6, -40000.0, 1e9, 3.5])
    assert _int16(values) == tuple(min(32767, max(-32768, round(float(v)))) for v in values)
    with pytest.raises(ValueError, match="non-finite"):
        _int16(np.array([1.0, np.nan, 2.0]))
