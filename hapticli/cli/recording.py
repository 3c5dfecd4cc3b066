"""The options that say how to read a recording hapticli did not write: which arm, which topics, and
whether its IMU acceleration includes gravity (shared by `detect` and `reconstruct SESSION`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import click

from hapticli.session.choice import GRAVITY_MODES, TopicChoice
from hapticli.session.schema import JOINT_STATES

if TYPE_CHECKING:
    from hapticli.config.arm import ArmConfig


def recording_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """--arm, --imu-topic, --joints-topic and --gravity, gathered into one `recording` argument."""
    options = [
        click.option(
            "--arm",
            "arm_name",
            metavar="planar4|arm6|ARM.toml",
            help="The arm the recording was made with (required for a recording without hapticli's "
            "metadata, e.g. another robot's bag; overrides the metadata's).",
        ),
        click.option(
            "--imu-topic",
            metavar="TOPIC",
            help="The sensor_msgs/Imu topic at the fingertip (default: the recording's only one).",
        ),
        click.option(
            "--joints-topic",
            default=JOINT_STATES.name,
            show_default=True,
            metavar="TOPIC",
            help="The sensor_msgs/JointState topic; the arm's joints are matched by name.",
        ),
        click.option(
            "--gravity",
            type=click.Choice(GRAVITY_MODES),
            default="auto",
            show_default=True,
            help="Whether a plain Imu topic's acceleration includes gravity (REP 145) or has it removed "
            "(auto: told from the data; -v says which).",
        ),
    ]
    for option in reversed(options):
        func = option(func)
    return func


@dataclass(frozen=True)
class RecordingChoice:
    arm: ArmConfig | None  # None: the arm in the recording's metadata
    topics: TopicChoice


def recording_choice(arm_name: str | None, imu_topic: str | None, joints_topic: str, gravity: str) -> RecordingChoice:
    """What the options say (the arm file loaded: a bad one fails before the recording is read)."""
    from hapticli.config.arm import load_arm

    arm = load_arm(arm_name) if arm_name is not None else None
    names = tuple(j.name for j in arm.joints) if arm is not None else None
    return RecordingChoice(arm, TopicChoice(imu=imu_topic, joints=joints_topic, joint_names=names, gravity=gravity))
