"""The ``ros2`` body: a robot driven through nav2 over rmw_zenoh, with no ROS installation.

Over the robot's own Zenoh session it is a ROS 2 node (``cavex_body`` in the
robot's namespace) as rmw_zenoh would make it: liveliness tokens for the node,
its two subscriptions and its three service clients; every query with its
attachment; payloads in CDR (:mod:`rosbody.interfaces`); names as
:mod:`rosbody.naming` writes them.

- ``move(to, step)`` sends nav2 a ``NavigateToPose`` goal (the pose of ``to``
  from the graph fragments, in the map frame; the goal's stamp is the plan step
  in seconds) through the action's ``send_goal`` service and waits on
  ``get_result``. A rejected or aborted goal raises :class:`Ros2BodyError`
  naming the robot, the goal and the status; so does odometry that stops or a
  result that does not come within ``goal_timeout``, after a ``cancel_goal``.
- ``position()`` is the place nearest the latest ``nav_msgs/Odometry``, within
  ``tolerance``; with no odometry for ``odometry_timeout`` seconds it raises.
- ``sense()`` is the latest ``cavex_msgs/msg/GraphFragment`` the robot's
  mapping published for the place it stands at.

A robot knows only the places its mapping has shown it: the poses come from the
graph fragments, never from the simulated world.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Any

import zenoh

from cavex.errors import Ros2BodyError
from executive.comm.store import MapFragment
from executive.robot.body import BodyContext
from planner.network import CommunicationEdge, Location, MobilityEdge
from planner.validation import parse_model
from rosbody.interfaces import RosTypes, dds_name, ros_types
from rosbody.naming import Attachment, Endpoint, key_expression, liveliness_token, qualified
from rosbody.settings import Ros2Settings

__all__ = ["GOAL_STATUS", "Ros2Body", "Ros2BodyError", "ros2_body"]

log = logging.getLogger("cavex.ros2")

GOAL_STATUS = {0: "unknown", 1: "accepted", 2: "executing", 3: "canceling", 4: "succeeded", 5: "canceled", 6: "aborted"}
"""action_msgs/msg/GoalStatus's statuses by number."""
_SUCCEEDED = 4
_ACTION = "nav2_msgs/action/NavigateToPose"
_PASSAGE_MOBILITY = 1
NODE = "cavex_body"
"""The body's node name."""


def _error_text(reply: zenoh.Reply) -> str:
    return reply.err.payload.to_string() if reply.err is not None else "an error without a message"


@dataclass
class _Stamped:
    value: Any
    at: float


class Ros2Body:
    """One robot's nav2 action client, odometry and graph subscriber over a Zenoh session."""

    def __init__(self, session: zenoh.Session, robot: str, settings: Ros2Settings, types: RosTypes | None = None) -> None:
        self.session = session
        self.robot = robot
        self.settings = settings
        self.types = types or ros_types()
        self.step_seconds = settings.step_seconds
        self.last_known: str | None = None
        self.moves = 0
        self.closing = False
        self.lock = threading.Lock()
        self.odometry: _Stamped | None = None
        self.fragments: dict[str, _Stamped] = {}
        self.places: dict[str, tuple[float, float]] = {}
        self.sequence = 0
        namespace = settings.namespace(robot)
        self.namespace = namespace
        action = qualified(namespace, settings.action)
        self.names = {
            "odometry": (qualified(namespace, settings.odometry), "nav_msgs/msg/Odometry"),
            "graph": (qualified(namespace, settings.graph), "cavex_msgs/msg/GraphFragment"),
            "send_goal": (f"{action}/_action/send_goal", f"{_ACTION}_SendGoal"),
            "get_result": (f"{action}/_action/get_result", f"{_ACTION}_GetResult"),
            "cancel_goal": (f"{action}/_action/cancel_goal", "action_msgs/srv/CancelGoal"),
        }
        self.keys = {what: key_expression(settings.domain, name, dds_name(t), self.types.type_hash(t))
                     for what, (name, t) in self.names.items()}
        self.gids = {what: os.urandom(16) for what in self.names}
        zid = str(session.info.zid)
        self.tokens = [liveliness_token(settings.domain, zid, 0, 0, namespace, NODE)]
        for entity, what in enumerate(self.names, start=1):
            name, t = self.names[what]
            kind = "MS" if what in ("odometry", "graph") else "SC"
            self.tokens.append(liveliness_token(settings.domain, zid, 0, entity, namespace, NODE,
                                                Endpoint(kind, name, dds_name(t), self.types.type_hash(t))))
        self._declared = [session.liveliness().declare_token(t) for t in self.tokens]
        self._subscribers = [
            session.declare_subscriber(self.keys["odometry"], self._on_odometry),
            session.declare_subscriber(self.keys["graph"], self._on_graph),
        ]

    # ------------------------------------------------------------------ listening
    def _on_odometry(self, sample: zenoh.Sample) -> None:
        try:
            msg = self.types.decode("nav_msgs/msg/Odometry", sample.payload.to_bytes())
        except Exception as exc:  # a bad sample is dropped, not fatal
            log.warning("%s: unreadable odometry: %s", self.robot, exc)
            return
        p = msg.pose.pose.position
        with self.lock:
            self.odometry = _Stamped((float(p.x), float(p.y)), time.monotonic())

    def _on_graph(self, sample: zenoh.Sample) -> None:
        try:
            msg = self.types.decode("cavex_msgs/msg/GraphFragment", sample.payload.to_bytes())
        except Exception as exc:
            log.warning("%s: unreadable graph fragment: %s", self.robot, exc)
            return
        with self.lock:
            for place in msg.places:
                self.places[place.id] = (float(place.position.x), float(place.position.y))
            self.fragments[msg.location] = _Stamped(msg, time.monotonic())

    # ------------------------------------------------------------------ position
    def _where(self) -> tuple[float, float]:
        """The latest odometry's position; waits for a first one and raises when it is too old."""
        limit = self.settings.odometry_timeout
        deadline = time.monotonic() + limit
        while True:
            with self.lock:
                odo = self.odometry
            now = time.monotonic()
            if odo is not None and now - odo.at <= limit:
                xy: tuple[float, float] = odo.value
                return xy
            if odo is not None or now > deadline:
                age = f"for {now - odo.at:.1f} s" if odo is not None else f"within {limit:g} s"
                raise Ros2BodyError(self.robot, None, "unknown",
                                    f"no odometry on {self.names['odometry'][0]} {age} (the timeout is {limit:g} s)")
            time.sleep(0.01)

    def _nearest(self, xy: tuple[float, float]) -> str | None:
        with self.lock:
            places = dict(self.places)
        best = min(places, key=lambda p: math.dist(places[p], xy), default=None)
        if best is None or math.dist(places[best], xy) > self.settings.tolerance:
            return None
        return best

    def position(self) -> str:
        xy = self._where()
        deadline = time.monotonic() + self.settings.odometry_timeout
        while (here := self._nearest(xy)) is None:  # the first graph fragment may come just after the odometry
            if time.monotonic() > deadline:
                raise Ros2BodyError(self.robot, None, "unknown",
                                    f"odometry ({xy[0]:.2f}, {xy[1]:.2f}) is not within {self.settings.tolerance:g} m "
                                    "of any place the robot's mapping has shown")
            time.sleep(0.01)
            xy = self._where()
        self.last_known = here
        return here

    # ------------------------------------------------------------------ services
    def _call(self, what: str, request: Any, timeout: float) -> Any:
        """One service call: a query with its attachment; the decoded response, or None without an answer."""
        name, t = self.names[what]
        with self.lock:
            self.sequence += 1
            seq = self.sequence
        attachment = Attachment(seq, time.time_ns(), self.gids[what]).encode()
        replies = self.session.get(self.keys[what], payload=self.types.encode(request), attachment=attachment,
                                   target=zenoh.QueryTarget.ALL_COMPLETE, timeout=timeout)
        for reply in replies:
            if reply.ok is None:
                raise Ros2BodyError(self.robot, None, "error", f"{name} answered an error: {_error_text(reply)}")
            if not self._answers(reply.ok, seq):
                continue
            return self.types.decode(f"{t}_Response", reply.ok.payload.to_bytes())
        return None

    def _answers(self, sample: zenoh.Sample, seq: int) -> bool:
        """Whether a reply answers request ``seq``: its attachment carries the request's number (a server may omit it)."""
        if sample.attachment is None:
            return True
        try:
            return Attachment.decode(sample.attachment.to_bytes()).sequence == seq
        except ValueError as exc:
            log.warning("%s: a reply with a malformed attachment: %s", self.robot, exc)
            return False

    def _uuid(self, goal_id: bytes) -> Any:
        import numpy as np

        return self.types.message("unique_identifier_msgs/msg/UUID", uuid=np.frombuffer(goal_id, dtype=np.uint8).copy())

    def _goal(self, goal_id: bytes, xy: tuple[float, float], step: int) -> Any:
        m = self.types.message
        stamp = m("builtin_interfaces/msg/Time", sec=step, nanosec=0)
        pose = m("geometry_msgs/msg/PoseStamped",
                 header=m("std_msgs/msg/Header", stamp=stamp, frame_id=self.settings.frame),
                 pose=m("geometry_msgs/msg/Pose", position=m("geometry_msgs/msg/Point", x=xy[0], y=xy[1], z=0.0),
                        orientation=m("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0)))
        goal = m(f"{_ACTION}_Goal", pose=pose, behavior_tree="")
        return m(f"{_ACTION}_SendGoal_Request", goal_id=self._uuid(goal_id), goal=goal)

    def cancel(self, goal_id: bytes) -> int | None:
        """Ask nav2 to cancel a goal; its return code (0: canceling), or None without an answer."""
        m = self.types.message
        stamp = m("builtin_interfaces/msg/Time", sec=0, nanosec=0)
        info = m("action_msgs/msg/GoalInfo", goal_id=self._uuid(goal_id), stamp=stamp)
        answer = self._call("cancel_goal", m("action_msgs/srv/CancelGoal_Request", goal_info=info), self.settings.answer_timeout)
        return None if answer is None else int(answer.return_code)

    # ------------------------------------------------------------------ moving
    def move(self, to: str, step: int | None = None) -> None:
        here = self.position()
        if to == here:
            return
        deadline = time.monotonic() + self.settings.odometry_timeout
        while True:  # a neighbour's pose comes with the fragment of where the robot stands, which may be on its way
            with self.lock:
                xy = self.places.get(to)
            if xy is not None:
                break
            if time.monotonic() > deadline:
                raise Ros2BodyError(self.robot, to, "not sent", f"the robot's mapping has shown no such place near {here!r}")
            time.sleep(0.005)
        goal_id = os.urandom(16)
        answer = self._call("send_goal", self._goal(goal_id, xy, step or 0), self.settings.answer_timeout)
        if answer is None:
            raise Ros2BodyError(self.robot, to, "unanswered",
                                f"no answer from {self.names['send_goal'][0]} within {self.settings.answer_timeout:g} s")
        if not answer.accepted:
            raise Ros2BodyError(self.robot, to, "rejected", f"nav2 refused goal {goal_id.hex()}")
        status = self._result(to, goal_id)
        if status != _SUCCEEDED:
            self._odometry_after(time.monotonic())
            raise Ros2BodyError(self.robot, to, GOAL_STATUS.get(status, str(status)), f"goal {goal_id.hex()}")
        deadline = time.monotonic() + self.settings.odometry_timeout
        while (at := self._nearest(self._where())) != to:  # odometry follows the result within a moment
            if time.monotonic() > deadline:
                raise Ros2BodyError(self.robot, to, "succeeded", f"but the odometry puts the robot at {at or 'no place'}")
            time.sleep(0.005)
        self.moves += 1
        self.last_known = to

    def _odometry_after(self, since: float) -> None:
        """Wait, up to the odometry timeout, for an odometry sample taken in after ``since``.

        A goal's result and the odometry come on different channels, so the
        result of a goal that failed may overtake the odometry of where the
        robot stopped; after this, :meth:`position` says where that is.
        """
        deadline = since + self.settings.odometry_timeout
        while time.monotonic() < deadline:
            with self.lock:
                odo = self.odometry
            if odo is not None and odo.at > since:
                return
            time.sleep(0.005)

    def _result(self, to: str, goal_id: bytes) -> int:
        """Wait on get_result while the odometry lives; cancel the goal and raise when it stops or time runs out."""
        request = self.types.message(f"{_ACTION}_GetResult_Request", goal_id=self._uuid(goal_id))
        name, t = self.names["get_result"]
        with self.lock:
            self.sequence += 1
            seq = self.sequence
        attachment = Attachment(seq, time.time_ns(), self.gids["get_result"]).encode()
        replies = self.session.get(self.keys["get_result"], payload=self.types.encode(request), attachment=attachment,
                                   target=zenoh.QueryTarget.ALL_COMPLETE, timeout=self.settings.goal_timeout)
        deadline = time.monotonic() + self.settings.goal_timeout
        while True:
            reply = replies.try_recv()
            if reply is not None:
                if reply.ok is None:
                    raise Ros2BodyError(self.robot, to, "error", f"{name}: {_error_text(reply)}")
                if self._answers(reply.ok, seq):
                    return int(self.types.decode(f"{t}_Response", reply.ok.payload.to_bytes()).status)
                continue
            why = None
            with self.lock:
                odo = self.odometry
            if odo is None or time.monotonic() - odo.at > self.settings.odometry_timeout:
                why = f"timed out: no odometry for {self.settings.odometry_timeout:g} s while driving"
            elif time.monotonic() > deadline:
                why = f"timed out: no result within {self.settings.goal_timeout:g} s"
            elif self.closing:
                why = "given up: the robot process shuts down"
            if why is not None:
                code = self.cancel(goal_id)
                said = "no answer to cancel_goal" if code is None else f"cancel_goal returned {code}"
                raise Ros2BodyError(self.robot, to, why, f"goal {goal_id.hex()} cancelled ({said})")
            time.sleep(0.002)

    # ------------------------------------------------------------------ sensing
    def sense(self) -> MapFragment:
        here = self.position()
        deadline = time.monotonic() + self.settings.odometry_timeout
        while True:
            with self.lock:
                seen = self.fragments.get(here)
            if seen is not None:
                break
            if time.monotonic() > deadline:
                raise Ros2BodyError(self.robot, None, "unknown", f"no graph fragment for {here!r} on {self.names['graph'][0]}")
            time.sleep(0.01)
        msg = seen.value
        mobility = [MobilityEdge(u=p.u, v=p.v, cost=float(p.cost), oneway=bool(p.oneway))
                    for p in msg.passages if int(p.kind) == _PASSAGE_MOBILITY]
        radio = [CommunicationEdge(u=p.u, v=p.v, cost=float(p.cost), oneway=bool(p.oneway))
                 for p in msg.passages if int(p.kind) != _PASSAGE_MOBILITY]
        near = [p.id for p in msg.places if p.id != here]
        return MapFragment(
            robot=self.robot,
            locations=[Location(id=p.id, xy=(float(p.position.x), float(p.position.y))) for p in msg.places],
            mobility_edges=mobility,
            communication_edges=radio,
            frontiers=[n for n in near if any(n in (e.u, e.v) for e in mobility)],
            explored=[here],
        )

    def close(self) -> None:
        """Stop listening and withdraw the liveliness tokens (the session stays the robot's)."""
        self.closing = True
        for s in self._subscribers:
            with contextlib.suppress(zenoh.ZError):
                s.undeclare()
        for token in self._declared:
            with contextlib.suppress(zenoh.ZError):
                token.undeclare()


def ros2_body(context: BodyContext) -> Ros2Body:
    """The ``ros2`` entry point of ``cavex.bodies``: settings from the scenario's ``ros2`` part."""
    given = context.settings.get("ros2") if context.settings else None
    if isinstance(given, Ros2Settings):
        return Ros2Body(context.session, context.robot, given)
    settings = parse_model(Ros2Settings, given or {}, "the scenario's ros2 settings")
    return Ros2Body(context.session, context.robot, settings)
