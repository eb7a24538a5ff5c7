"""``cavex ros2-standin``: one simulated ROS 2 robot that answers nav2's ``navigate_to_pose`` over rmw_zenoh.

It is what a real robot with nav2, rmw_zenoh and a mapping node would show
cavex's ``ros2`` body:

- a node ``standin`` in the robot's namespace, announced by liveliness tokens
  (the node; publishers of odometry, graph fragments and the action's status;
  the three service servers of the action);
- the action's ``send_goal``, ``get_result`` and ``cancel_goal`` as Zenoh
  queryables, every reply with the request's sequence number and GID;
- ``nav_msgs/msg/Odometry`` from its first second on, at 20 Hz (between two
  places while it drives), and the ``cavex_msgs/msg/GraphFragment`` of the place
  it stands at, twice a second and at every arrival.

With ``--mission`` its moves are made by the mission's world service, so the
simulated radio still sees it where it is; with ``--world`` it drives its own
copy of the world. ``misbehave`` makes one goal go wrong for tests: ``reject``
refuses it, ``abort`` stops halfway and aborts, ``silence`` stops the odometry
and never ends the goal (until it is cancelled).
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import zenoh

import rosdefs
from cavex.errors import ExecutiveError
from sim.standin.idl import Interfaces
from sim.standin.wire import read_attachment, ros_key, ros_token, write_attachment

__all__ = ["AloneWorld", "Misbehaviour", "MissionWorld", "StandIn"]

log = logging.getLogger("cavex.standin")

_NAV = "nav2_msgs/action/NavigateToPose"
_ACCEPTED, _EXECUTING, _SUCCEEDED, _CANCELED, _ABORTED = 1, 2, 4, 5, 6
_TERMINAL = (_SUCCEEDED, _CANCELED, _ABORTED)
_ODOMETRY_HZ = 20.0
_STATUS_KEPT = 8
"""How many of the latest goals the status topic lists."""
_Handler = Callable[[dict[str, Any], Any, tuple[int, bytes]], "dict[str, Any] | None"]
"""A service's handler: (request, query, (sequence, client GID)) -> the response, or None to answer later."""


class Motion:
    """Where the stand-in is and how it drives: its own world, or the mission's world service."""

    move_seconds: float

    def here(self) -> str:
        raise NotImplementedError

    def seen(self) -> dict[str, Any]:
        """``location``, ``locations`` (id, xy), ``mobility_edges``, ``communication_edges`` where it stands."""
        raise NotImplementedError

    def drive(self, to: str, step: int) -> None:
        """Drive to the neighbour ``to``; blocks for the move. Raises ExecutiveError when it cannot."""
        raise NotImplementedError


class AloneWorld(Motion):
    """A copy of a world that only this robot drives in, starting at the base."""

    def __init__(self, world: Any, time_scale: float) -> None:
        self.world = world
        self.at = world.base
        self.move_seconds = world.step_seconds * time_scale

    def here(self) -> str:
        return str(self.at)

    def seen(self) -> dict[str, Any]:
        net = self.world.network
        here = self.at
        mobility = [e.model_dump(mode="json") for e in net.mobility_edges if here in (e.u, e.v)]
        radio = [e.model_dump(mode="json") for e in net.communication_edges if here in (e.u, e.v)]
        ids = {here} | {x for e in mobility for x in (e["u"], e["v"])}  # a radio link does not show where it leads
        return {"location": here, "locations": [loc.model_dump(mode="json") for loc in net.locations if loc.id in ids],
                "mobility_edges": mobility, "communication_edges": radio}

    def drive(self, to: str, step: int) -> None:
        if not self.world.network.mobility.has_edge(self.at, to):
            raise ExecutiveError(f"no passage from {self.at!r} to {to!r}")
        time.sleep(self.move_seconds)
        self.at = to


class MissionWorld(Motion):
    """The robot of a running mission: the world service moves it and says what it sees."""

    def __init__(self, session: zenoh.Session, mission: str, robot: str) -> None:
        from sim.world_client import WorldClient, wait_for_world

        info = wait_for_world(session, mission, timeout=30.0)
        self.move_seconds = float(info["move_seconds"])
        self.client = WorldClient(session, mission, robot, timeout=10.0)
        self._seen: dict[str, dict[str, Any]] = {}
        """What the world showed at each place (the cave does not change): asked once per place."""
        self._asking = threading.Lock()
        self.at = self.client.position().location

    def here(self) -> str:
        return str(self.at)

    def seen(self) -> dict[str, Any]:
        with self._asking:  # one question at a time: a second caller waits for the answer instead of asking again
            at = self.at
            if at not in self._seen:
                view = self.client.sense()
                self._seen[str(view["location"])] = view  # filed where the world says it stands, which a move
                if view["location"] != at:  # that just ended may have changed before ``at`` did
                    return view
            return self._seen[at]

    def drive(self, to: str, step: int) -> None:
        self.client.move(to, step)  # answered once the robot has arrived
        self.at = to


@dataclass
class Misbehaviour:
    """One goal (the ``goal``-th, from 1) that goes wrong."""

    how: Literal["reject", "abort", "silence"]
    goal: int = 1


@dataclass
class _Goal:
    goal_id: bytes
    to: str
    step: int
    status: int = _ACCEPTED
    waiters: list[tuple[Any, tuple[int, bytes]]] = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)


class StandIn:
    """The stand-in robot: serves the action, publishes odometry and graph fragments until closed."""

    def __init__(self, session: zenoh.Session, robot: str, motion: Motion, *, domain: int = rosdefs.DOMAIN,
                 namespace: str | None = None, odometry: str = rosdefs.ODOMETRY, action: str = rosdefs.ACTION,
                 graph: str = rosdefs.GRAPH, frame: str = rosdefs.FRAME, misbehave: Misbehaviour | None = None) -> None:
        self.session = session
        self.robot = robot
        self.motion = motion
        self.frame = frame
        self.misbehave = misbehave
        self.idl = Interfaces(rosdefs.definition)
        self.namespace = namespace if namespace is not None else rosdefs.namespace(robot)
        self.goals: dict[bytes, _Goal] = {}
        self.count = 0
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.silent = False
        self.xy = self._xy(motion.here())
        self.sequence = 0
        zid = str(session.info.zid)
        node = (0, self.namespace, "standin")
        served = {"send_goal": self._send_goal, "get_result": self._get_result, "cancel_goal": self._cancel_goal}
        service_types = {"send_goal": f"{_NAV}_SendGoal", "get_result": f"{_NAV}_GetResult",
                         "cancel_goal": "action_msgs/srv/CancelGoal"}
        topics = {"odometry": (odometry, "nav_msgs/msg/Odometry"), "graph": (graph, "cavex_msgs/msg/GraphFragment"),
                  "status": (f"{action}/_action/status", "action_msgs/msg/GoalStatusArray")}
        tokens = [ros_token(domain, zid, node)]
        self.publishers: dict[str, Any] = {}
        self.gids: dict[str, bytes] = {}
        entity = 0
        for what, (name, interface) in topics.items():
            entity += 1
            h = self.idl.type_hash(interface)
            tokens.append(ros_token(domain, zid, node, "MP", entity, (name, interface, h)))
            self.publishers[what] = session.declare_publisher(ros_key(domain, self.namespace, name, interface, h))
            self.gids[what] = os.urandom(16)
        self.queryables = []
        for what, handler in served.items():
            entity += 1
            name, interface = f"{action}/_action/{what}", service_types[what]
            h = self.idl.type_hash(interface)
            tokens.append(ros_token(domain, zid, node, "SS", entity, (name, interface, h)))
            self.queryables.append(session.declare_queryable(ros_key(domain, self.namespace, name, interface, h),
                                                             self._serving(what, interface, handler), complete=True))
        self.tokens = [session.liveliness().declare_token(t) for t in tokens]
        self.token_keys = tokens
        self._threads = [threading.Thread(target=self._odometry_loop, name=f"{robot}-odom", daemon=True),
                         threading.Thread(target=self._graph_loop, name=f"{robot}-graph", daemon=True)]
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ publishing
    def _xy(self, location: str) -> tuple[float, float]:
        for loc in self.motion.seen()["locations"]:
            if loc["id"] == location:
                if loc.get("xy") is None:
                    raise ExecutiveError(f"location {location!r} has no coordinates: a ROS 2 robot needs poses")
                return float(loc["xy"][0]), float(loc["xy"][1])
        raise ExecutiveError(f"location {location!r} is not where the stand-in stands nor next to it")

    def _put(self, what: str, interface: str, value: dict[str, Any]) -> None:
        with self.lock:
            self.sequence += 1
            seq = self.sequence
        try:
            self.publishers[what].put(self.idl.encode(interface, value),
                                      attachment=write_attachment(seq, time.time_ns(), self.gids[what]))
        except zenoh.ZError as exc:
            if not self.stop.is_set():
                log.warning("stand-in %s could not publish %s: %s", self.robot, what, exc)

    def _header(self) -> dict[str, Any]:
        now = time.time_ns()
        return {"stamp": {"sec": now // 1_000_000_000, "nanosec": now % 1_000_000_000}, "frame_id": self.frame}

    def _odometry_loop(self) -> None:
        while not self.stop.wait(1.0 / _ODOMETRY_HZ):
            if not self.silent:
                self.publish_odometry()

    def publish_odometry(self) -> None:
        """Where the robot is now, as nav_msgs/msg/Odometry in the map frame."""
        zero3 = {"x": 0.0, "y": 0.0, "z": 0.0}
        x, y = self.xy
        self._put("odometry", "nav_msgs/msg/Odometry", {
            "header": self._header(), "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                              "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": zero3, "angular": zero3}, "covariance": [0.0] * 36}})

    def publish_graph(self) -> None:
        """The graph fragment of where the robot stands."""
        seen = self.motion.seen()
        passages = [{"kind": kind, "u": e["u"], "v": e["v"], "cost": float(e.get("cost", 1.0)), "oneway": bool(e.get("oneway"))}
                    for kind, edges in ((1, seen["mobility_edges"]), (2, seen["communication_edges"])) for e in edges]
        here = seen["location"]
        order = [here, *sorted({x for p in passages for x in (p["u"], p["v"])} - {here})]
        xy = {loc["id"]: loc.get("xy") or (math.nan, math.nan) for loc in seen["locations"]}
        self._put("graph", "cavex_msgs/msg/GraphFragment", {
            "header": self._header(), "location": here,
            "places": [{"id": p, "position": {"x": float(xy[p][0]), "y": float(xy[p][1]), "z": 0.0}} for p in order],
            "passages": passages})

    def _graph_loop(self) -> None:
        while not self.stop.is_set():
            try:
                self.publish_graph()
            except ExecutiveError as exc:  # the world is busy or gone for a moment
                log.warning("stand-in %s: no graph fragment: %s", self.robot, exc)
            self.stop.wait(0.5)

    def _status(self) -> None:
        with self.lock:  # the goals under way and the last few that ended (nav2 keeps ended ones for a while)
            goals = [(g.goal_id, g.status) for g in list(self.goals.values())[-_STATUS_KEPT:]]
        self._put("status", "action_msgs/msg/GoalStatusArray", {"status_list": [
            {"goal_info": {"goal_id": {"uuid": gid}, "stamp": {"sec": 0, "nanosec": 0}}, "status": s} for gid, s in goals]})

    # ------------------------------------------------------------------ serving
    def _serving(self, what: str, interface: str, handler: _Handler) -> Callable[[zenoh.Query], None]:
        def serve(query: zenoh.Query) -> None:
            try:
                raw = query.attachment.to_bytes() if query.attachment is not None else b""
                seq, _stamp, gid = read_attachment(raw)
                request = self.idl.decode(f"{interface}_Request", query.payload.to_bytes() if query.payload else b"")
            except Exception as exc:
                log.warning("stand-in %s: bad %s request: %s", self.robot, what, exc)
                query.reply_err(f"bad {what} request: {exc}")
                return
            answer = handler(request, query, (seq, gid))
            if answer is not None:
                self._reply(query, interface, answer, (seq, gid))

        return serve

    def _reply(self, query: Any, interface: str, answer: dict[str, Any], asked: tuple[int, bytes]) -> None:
        seq, gid = asked
        try:
            query.reply(query.key_expr, self.idl.encode(f"{interface}_Response", answer),
                        attachment=write_attachment(seq, time.time_ns(), gid))
        except zenoh.ZError as exc:
            log.warning("stand-in %s could not answer: %s", self.robot, exc)

    def _target(self, goal: dict[str, Any]) -> str | None:
        p = goal["pose"]["pose"]["position"]
        best = None
        for loc in self.motion.seen()["locations"]:
            if loc.get("xy") is not None and math.dist(loc["xy"], (p["x"], p["y"])) < 1e-3:
                best = loc["id"]
        return best

    def _send_goal(self, request: dict[str, Any], query: Any, asked: tuple[int, bytes]) -> dict[str, Any]:
        goal_id = bytes(request["goal_id"]["uuid"])
        with self.lock:
            self.count += 1
            number = self.count
        how = self.misbehave.how if self.misbehave is not None and self.misbehave.goal == number else None
        now = time.time_ns()
        stamp = {"sec": now // 1_000_000_000, "nanosec": now % 1_000_000_000}
        to = self._target(request["goal"])
        if how == "reject" or to is None:
            log.info("stand-in %s rejects goal %d (%s)", self.robot, number, "told to" if how else "no such place")
            return {"accepted": False, "stamp": stamp}
        goal = _Goal(goal_id, to, int(request["goal"]["pose"]["header"]["stamp"]["sec"]))
        with self.lock:
            self.goals[goal_id] = goal
        threading.Thread(target=self._execute, args=(goal, how), name=f"{self.robot}-goal", daemon=True).start()
        return {"accepted": True, "stamp": stamp}

    def _finish(self, goal: _Goal, status: int) -> None:
        with self.lock:
            if goal.status in _TERMINAL:
                return
            goal.status = status
            waiters, goal.waiters = goal.waiters, []
        goal.done.set()
        for query, asked in waiters:
            self._reply(query, f"{_NAV}_GetResult", self._result(goal), asked)
            del query  # the query ends when its last reference goes
        self._status()

    @staticmethod
    def _result(goal: _Goal) -> dict[str, Any]:
        code = 0 if goal.status == _SUCCEEDED else 9000
        return {"status": goal.status, "result": {"error_code": code, "error_msg": "" if code == 0 else "goal did not succeed"}}

    def _execute(self, goal: _Goal, how: str | None) -> None:
        goal.status = _EXECUTING
        self._status()
        start, end = self.xy, self._xy(goal.to)
        if how == "silence":
            self.silent = True  # the odometry stops and the goal hangs, as a robot whose driver died
            goal.done.wait()
            return
        if how == "abort":
            steps = 10
            for i in range(1, steps + 1):
                if goal.done.wait(self.motion.move_seconds / 2 / steps):
                    return
                f = 0.5 * i / steps
                self.xy = (start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1]))
            self.publish_odometry()  # where it stopped, before it says so
            self._finish(goal, _ABORTED)
            return
        try:
            self.motion.drive(goal.to, goal.step)
        except ExecutiveError as exc:
            log.warning("stand-in %s could not drive to %s: %s", self.robot, goal.to, exc)
            self._finish(goal, _ABORTED)
            return
        self.xy = end
        self.publish_odometry()  # at once, not at the next tick: the body checks where the robot is on success
        self._finish(goal, _SUCCEEDED)
        self.publish_graph()  # the mapping's view of the new place (on a mission, the world's sensing) comes after

    def _get_result(self, request: dict[str, Any], query: Any, asked: tuple[int, bytes]) -> dict[str, Any] | None:
        goal_id = bytes(request["goal_id"]["uuid"])
        with self.lock:
            goal = self.goals.get(goal_id)
            if goal is not None and goal.status not in _TERMINAL:
                goal.waiters.append((query, asked))  # answered when the goal ends
                return None
        if goal is None:
            return {"status": 0, "result": {"error_code": 9000, "error_msg": "unknown goal"}}
        return self._result(goal)

    def _cancel_goal(self, request: dict[str, Any], query: Any, asked: tuple[int, bytes]) -> dict[str, Any]:
        info = request["goal_info"]
        goal_id = bytes(info["goal_id"]["uuid"])
        with self.lock:
            goal = self.goals.get(goal_id)
        if goal is None:
            return {"return_code": 2, "goals_canceling": []}
        if goal.status in _TERMINAL:
            return {"return_code": 3, "goals_canceling": []}
        self._finish(goal, _CANCELED)
        return {"return_code": 0, "goals_canceling": [info]}

    # ------------------------------------------------------------------ ending
    def close(self) -> None:
        """Stop publishing and serving; withdraw the tokens."""
        self.stop.set()
        for goal in list(self.goals.values()):
            self._finish(goal, _ABORTED)
        for t in self._threads:
            t.join(timeout=2.0)
        for entity in [*self.queryables, *self.publishers.values(), *self.tokens]:
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()
