"""Choosing the camera and motion topics of a log by message type.

- Camera: the one ``sensor_msgs/Image`` or ``CompressedImage`` topic with messages; ``--camera-topic`` chooses
  among several (more than one is an error listing them).
- Motion: the one ``nav_msgs/Odometry`` topic (twist, else pose differences). ``--odom-topic`` chooses any
  Odometry, ``geometry_msgs/Twist`` or ``TwistStamped`` topic: naming a cmd_vel topic is the user's choice.
- cmd_vel as a fallback only on request: a log without odometry is refused by default (the error names its
  cmd_vel topics), because commanded speed is not motion (a robot pushing against a wall gets GO labels from its
  commands). ``--speed-source cmd_vel`` (``speed_source="cmd_vel"``) lets a log without odometry use its one
  Twist/TwistStamped topic; logs with odometry still use it. Frames labelled so have ``speed_source`` ``cmd_vel``.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.errors import SourceError
from pipeline.readers.base import CAMERA_TYPES, CMD_VEL_TYPES, ODOMETRY_TYPES, TopicInfo


@dataclass(frozen=True)
class TopicChoice:
    """The topics an ingest reads."""

    camera: TopicInfo
    motion: TopicInfo


def _fmt(topics: list[TopicInfo]) -> str:
    return ", ".join(f"{t.topic} ({t.msgtype.split('/')[-1]}, {t.count} msgs)" for t in topics)


def _pick(where: object, topics: list[TopicInfo], types: tuple[str, ...], wanted: str | None, what: str,
          option: str) -> TopicInfo | None:
    if wanted is not None:
        for t in topics:
            if t.topic == wanted or t.topic.lstrip("/") == wanted.lstrip("/"):
                if t.msgtype not in types:
                    raise SourceError(where, f"{option} {wanted} is a {t.msgtype}, not a {what} topic",
                                      f"choose one of: {_fmt([x for x in topics if x.msgtype in types]) or 'none'}")
                if t.count == 0:
                    raise SourceError(where, f"{option} {wanted} has no messages", "choose another topic")
                return t
        raise SourceError(where, f"{option} {wanted} is not in the log",
                          f"topics of that kind: {_fmt([x for x in topics if x.msgtype in types]) or 'none'}")
    cands = [t for t in topics if t.msgtype in types and t.count > 0]
    if len(cands) > 1:
        raise SourceError(where, f"{len(cands)} {what} topics: {_fmt(cands)}", f"choose one with {option}")
    return cands[0] if cands else None


#: ``--speed-source`` values: ``odometry`` (default: odometry only) and ``cmd_vel`` (cmd_vel where a log has none).
SPEED_SOURCES = ("odometry", "cmd_vel")


def choose_topics(where: object, topics: list[TopicInfo], camera_topic: str | None = None,
                  odom_topic: str | None = None, speed_source: str = "odometry") -> TopicChoice:
    """Choose the camera and motion topics.

    Args:
        where: The source named in errors.
        topics: The log's topics.
        camera_topic: ``--camera-topic`` (``None``: by type).
        odom_topic: ``--odom-topic`` (``None``: by type); any Odometry, Twist or TwistStamped topic.
        speed_source: ``odometry``, or ``cmd_vel`` to fall back to a cmd_vel topic when there is no odometry.

    Raises:
        SourceError: a topic is missing, empty, of the wrong type, or ambiguous (the candidates are listed); a log
            has only cmd_vel and ``speed_source`` is ``odometry``.
    """
    camera = _pick(where, topics, CAMERA_TYPES, camera_topic, "camera", "--camera-topic")
    if camera is None:
        raise SourceError(where, f"no camera topic (Image/CompressedImage) among {len(topics)} topics"
                          + (f": {_fmt(topics)}" if topics else ""),
                          "record a camera topic, or pass the right file")
    motion = _pick(where, topics, ODOMETRY_TYPES + CMD_VEL_TYPES if odom_topic else ODOMETRY_TYPES,
                   odom_topic, "odometry", "--odom-topic")
    if motion is not None:
        return TopicChoice(camera, motion)
    commands = [t for t in topics if t.msgtype in CMD_VEL_TYPES and t.count > 0]
    if commands and speed_source != "cmd_vel":
        names = ", ".join(t.topic for t in commands)
        raise SourceError(where, "no odometry topic",
                          f"this log has cmd_vel topic{'s' if len(commands) > 1 else ''} {names}: pass "
                          "--speed-source cmd_vel to label from commanded speed (a robot pushing against a wall gets "
                          "GO labels from its commands) or --odom-topic")
    motion = _pick(where, topics, CMD_VEL_TYPES, None, "cmd_vel", "--odom-topic")
    if motion is None:
        raise SourceError(where, "no motion topic (nav_msgs/Odometry, or geometry_msgs/Twist as cmd_vel)",
                          "record odometry, or give a video its odometry with --odometry")
    return TopicChoice(camera, motion)
