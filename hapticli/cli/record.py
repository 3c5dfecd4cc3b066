"""`hapticli record`: guarded exploration of an object, on a real arm or on the simulated bench."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from hapticli.cli.common import handle_errors, progress_for, signal_exit_code
from hapticli.cli.options import FiniteFloat, InputFile, Length, file_metavar
from hapticli.errors import InputError
from hapticli.io.outputs import SESSION_SUFFIXES, Output, check_new_file, check_outputs
from hapticli.record.settings import RecordSummary
from hapticli.record.stopping import StopRequest, stop_on_signals

if TYPE_CHECKING:  # the recorder and its numerical stack are imported when a recording starts
    from collections.abc import Callable

    from hapticli.config.arm import ArmConfig
    from hapticli.record.explore import ExplorePlanner, Region
    from hapticli.record.plan import Plan
    from hapticli.record.rays import RaySource


def _plan(
    plan_path: str | None,
    contacts: int | None,
    mesh_for_spread,
    arm: ArmConfig,
    default_count: int,
    seed: int,
    speed: float,
) -> Plan:
    from hapticli.record.plan import load_plan
    from hapticli.record.reach import STANDOFF
    from hapticli.record.spread import spread_rays

    if plan_path is not None and contacts is not None:
        raise InputError("give either --plan or --contacts, not both")
    if plan_path is not None:
        plan = load_plan(plan_path)
        if mesh_for_spread is not None:  # an object model gives travel a safe height over it
            plan = plan.with_object(float(mesh_for_spread().bounds[1, 2]), STANDOFF)
        return plan
    if mesh_for_spread is None:
        raise InputError(
            "a real arm needs --plan PLAN.toml, or --contacts N with --object STL (a rough "
            "model of the object in the arm's base frame), or --explore N with --region BOX"
        )
    return spread_rays(mesh_for_spread(), arm, default_count if contacts is None else contacts, seed, speed)


@dataclasses.dataclass(frozen=True)
class RayChoice:
    """Where the rays come from: a plan file (--plan), a spread over a known object (--contacts), or an
    exploration (--explore)."""

    plan_path: str | None
    contacts: int | None
    exploration: Exploration | None

    def source(
        self, mesh_for_spread, arm: ArmConfig, default_count: int, seed: int, speed: float, report: Callable
    ) -> RaySource:
        """The rays: an exploration sees only its region (by default around the simulated object's box)."""
        if self.exploration is not None:
            bounds = None if mesh_for_spread is None else mesh_for_spread().bounds
            return self.exploration.planner(arm, bounds, seed, speed, report)
        return _plan(self.plan_path, self.contacts, mesh_for_spread, arm, default_count, seed, speed)


@dataclasses.dataclass(frozen=True)
class Exploration:
    """--explore N [--region BOX] [--until STD]: what the options ask for (the planner checks the values)."""

    touches: int
    region: Region | None  # None: with --sim, around the simulated object
    until: float | None

    @classmethod
    def from_options(
        cls, touches: int | None, region: str | None, until: float | None, plan: str | None, contacts: int | None
    ) -> Exploration | None:
        from hapticli.record.explore import Region

        if touches is None:
            if region is not None or until is not None:
                raise InputError("--region and --until are for --explore N")
            return None
        if plan is not None or contacts is not None:
            raise InputError("--explore chooses its own rays: give it without --plan and --contacts")
        return cls(touches, None if region is None else Region.parse(region, "--region"), until)

    def planner(self, arm: ArmConfig, bounds, seed: int, speed: float, report: Callable) -> ExplorePlanner:
        """The planner over the given region, else around `bounds` (the simulated object's, (2, 3))."""
        from hapticli.record.explore import ExplorePlanner, Region

        region = self.region if self.region is not None else Region.around(bounds)
        planner = ExplorePlanner(
            region, arm, self.touches, until=self.until, approach_speed=speed, seed=seed, report=report
        )  # checks the values first: a refused option prints nothing else
        if self.region is None:
            report(f"record: exploring the region {region.text()} m (the simulated object's box grown by 3 cm)")
        return planner


def _finish(output: str, summary: RecordSummary) -> None:
    if not summary.imu_samples and not summary.joint_samples:
        click.echo(f"{output}: not written: nothing was recorded ({summary.line()})")
    else:
        click.echo(f"{output}: {summary.line()}")
    if summary.fault is not None:
        raise summary.fault
    if summary.stopped:
        click.echo(f"error: stopped by {summary.stopped}; {output} holds everything recorded until then", err=True)
        sys.exit(signal_exit_code(summary.stopped))


@click.command("record")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(),
    metavar=file_metavar("SESSION", SESSION_SUFFIXES),
    help="Session file to write (MCAP, ROS 2 profile); not '-': a session is written in place as it is recorded.",
)
@click.option(
    "--sim",
    "sim_object",
    metavar="OBJECT",
    help="Run on the simulated bench with this object: stairs, halfpipe or an STL path.",
)
@click.option(
    "--arm",
    "arm_name",
    default="planar4",
    show_default=True,
    metavar="planar4|arm6|ARM.toml",
    help="Arm file (a shipped arm by name, or a path).",
)
@click.option(
    "--plan",
    "plan_path",
    type=InputFile("a plan", dir_okay=False),
    metavar="PLAN.toml",
    help="Plan file: a TOML list of rays.",
)
@click.option(
    "--contacts",
    type=int,
    metavar="N",
    help="Spread this many approach rays over the reachable surface "
    "(simulation default: 15 on stairs, 13 on halfpipe, as in the paper).",
)
@click.option(
    "--explore",
    "touches",
    type=int,
    metavar="N",
    help="Explore an unknown object: make N touches, each chosen from the GPIS posterior of the ones before "
    "(instead of --plan or --contacts).",
)
@click.option(
    "--region",
    metavar="XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX",
    help="--explore: the box (m, base frame, units allowed) that holds the object: all the planner knows "
    "(with --sim default: the object's box grown by 3 cm, from the table up; a real arm needs it).",
)
@click.option(
    "--until",
    type=Length(),
    metavar="LENGTH",
    help="--explore: stop earlier once the largest posterior std on the predicted surface is below this "
    "length (e.g. 2mm).",
)
@click.option(
    "--object",
    "object_stl",
    type=InputFile("a mesh", dir_okay=False),
    metavar="OBJECT.stl",
    help="Real arm with --contacts: the object's rough model (STL, metres, in the base frame).",
)
@click.option(
    "--sim-config",
    type=InputFile("a sim file", dir_okay=False),
    metavar="SIM.toml",
    help="Simulation parameters (TOML).",
)
@click.option("--seed", type=int, metavar="N", default=0, show_default=True, help="Seed of every simulated noise.")
@click.option(
    "--lockstep/--realtime",
    "lockstep",
    default=None,
    help="Simulated bench: lock-step (the default: the clock moves only while the recorder waits; as "
    "fast as the CPU allows, the same seed gives the same session) or real-time (every device a "
    "thread on a scaled clock).",
)
@click.option(
    "--time-scale",
    type=FiniteFloat(min=0, min_open=True),
    help="Real-time bench: simulated seconds per wall second (implies --realtime; default: the sim file's).",
)
@click.option("--can-interface", metavar="NAME", help="python-can interface, instead of the arm file's.")
@click.option("--can-channel", metavar="CHANNEL", help="CAN channel, instead of the arm file's.")
@click.option("--port", metavar="URL", help="Serial port (any pyserial URL) of the sensor, instead of the arm file's.")
@click.option("--force", is_flag=True, help="Replace OUTPUT if it exists (once the new session holds a sample).")
@handle_errors
def cmd(
    output: str,
    sim_object: str | None,
    arm_name: str,
    plan_path: str | None,
    contacts: int | None,
    touches: int | None,
    region: str | None,
    until: float | None,
    object_stl: str | None,
    sim_config: str | None,
    seed: int,
    lockstep: bool | None,
    time_scale: float | None,
    can_interface: str | None,
    can_channel: str | None,
    port: str | None,
    force: bool,
) -> None:
    """Drive the arm along approach rays, stop on contact, record everything to OUTPUT.

    \b
    simulated:  hapticli record --sim stairs -o session.mcap
                hapticli record --sim part.stl --arm arm6 --contacts 100 -o session.mcap
    exploring:  hapticli record --sim halfpipe --explore 13 -o session.mcap
    real arm:   hapticli record --arm my_arm.toml --plan plan.toml -o session.mcap
                hapticli record --arm my_arm.toml --explore 20 --region 0.2,-0.1,0,0.4,0.1,0.15 -o s.mcap
    """
    from hapticli.config.arm import SHIPPED_ARMS, load_arm

    inputs = [arm_name if arm_name not in SHIPPED_ARMS else None, plan_path, sim_config, sim_object, object_stl]
    check_outputs([Output("-o", output, SESSION_SUFFIXES)], inputs)
    check_new_file(output, replace=force)
    arm = load_arm(arm_name)
    stop = StopRequest()
    rays = RayChoice(plan_path, contacts, Exploration.from_options(touches, region, until, plan_path, contacts))
    if sim_object is not None:
        _record_sim(output, arm, sim_object, rays, sim_config, seed, time_scale, lockstep, stop, force)
    else:
        if sim_config is not None or time_scale is not None or lockstep is not None:
            raise InputError("--sim-config, --time-scale and --lockstep/--realtime need --sim OBJECT")
        _record_real(output, arm, rays, object_stl, seed, can_interface, can_channel, port, stop, force)


def _record_sim(
    output: str,
    arm: ArmConfig,
    sim_object: str,
    rays: RayChoice,
    sim_config: str | None,
    seed: int,
    time_scale: float | None,
    lockstep: bool | None,
    stop: StopRequest,
    force: bool,
) -> None:
    from hapticli.record.benches import record_simulated
    from hapticli.record.spread import DEFAULT_CONTACTS
    from hapticli.sim.config import load_sim_config
    from hapticli.sim.world import object_in_base

    overrides: dict = {"object": {"name": sim_object}}
    if time_scale is not None and lockstep:
        raise InputError("--time-scale is for the real-time bench: lock-step time has no scale")
    if time_scale is not None:
        overrides["time_scale"] = time_scale
        lockstep = False
    if lockstep is not None:
        overrides["lockstep"] = lockstep
    sim = load_sim_config(sim_config, seed=seed, overrides=overrides, arm_defaults=arm.sim_defaults)
    count = DEFAULT_CONTACTS.get(sim_object, 15)
    # plan before the bench is up: once the emulated Arduino sends, nothing may keep the reader waiting
    mesh = object_in_base(sim)
    report = progress_for(output)
    plan = rays.source(lambda: mesh, arm, count, seed, sim.approach_speed, report)
    report(
        f"record: {plan.planned} rays{' at most' if rays.exploration else ''} on the simulated {sim_object} "
        f"with arm {arm.name} "
        f"({'lock-step' if sim.lockstep else f'time scale {sim.time_scale:g}'}, seed {seed})"
    )
    with stop_on_signals(stop):
        summary = record_simulated(output, arm, sim, mesh, plan, stop=stop, report=report, replace=force)
    _finish(output, summary)


def _record_real(
    output: str,
    arm: ArmConfig,
    rays: RayChoice,
    object_stl: str | None,
    seed: int,
    can_interface: str | None,
    can_channel: str | None,
    port: str | None,
    stop: StopRequest,
    force: bool,
) -> None:
    from hapticli.hardware.canopen_bus import CanOpenJointBus
    from hapticli.hardware.clock import WallClock
    from hapticli.hardware.sensor import SerialSensorLink
    from hapticli.record.benches import record_session
    from hapticli.record.plan import DEFAULT_APPROACH_SPEED

    def rough_model():
        import trimesh

        try:
            return trimesh.load(object_stl, force="mesh")
        except Exception as exc:  # trimesh raises many kinds on malformed files
            raise InputError(f"{object_stl}: cannot read mesh: {exc}") from None

    if object_stl is not None and not Path(object_stl).is_file():
        raise InputError(f"{object_stl}: no such mesh file")
    if rays.exploration is not None and rays.exploration.region is None:
        raise InputError("--explore on a real arm needs --region XMIN,YMIN,ZMIN,XMAX,YMAX,ZMAX (m, base frame)")
    report = progress_for(output)
    plan = rays.source(rough_model if object_stl else None, arm, 15, seed, DEFAULT_APPROACH_SPEED, report)
    bus = dataclasses.replace(
        arm.bus, interface=can_interface or arm.bus.interface, channel=can_channel or arm.bus.channel
    )
    sensor_cfg = dataclasses.replace(arm.sensor, port=port or arm.sensor.port)
    arm = dataclasses.replace(arm, bus=bus, sensor=sensor_cfg)
    clock = WallClock()
    report(
        f"record: {plan.planned} rays with arm {arm.name} on {bus.interface}:{bus.channel}, sensor {arm.sensor.port}"
    )
    with (
        SerialSensorLink(arm.sensor.port, arm.sensor.baudrate, clock) as sensor,
        CanOpenJointBus(arm, None, clock) as joints,
        stop_on_signals(stop),
    ):
        summary = record_session(output, arm, joints, sensor, clock, plan, stop=stop, report=report, replace=force)
    _finish(output, summary)
