"""The planner's Zenoh node: receives state, goals and maps, publishes waypoints and the map.

Zenoh callbacks only decode, validate and store the newest input; planning and publishing happen in
:meth:`PlannerNode.run`'s loop, so a slow plan never blocks Zenoh's threads.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import zenoh

from footfall_planner import messages as msgs
from footfall_planner.geometry import Obstacles, Pose
from footfall_planner.maps import WorldMap
from footfall_planner.planning import PlanningError, Replanner

log = logging.getLogger(__name__)

LOGGED_REJECTIONS_PER_TOPIC = 20


@dataclass
class Counters:
    """Per-topic received and rejected message counts."""

    received: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def summary(self) -> str:
        """One-line summary, e.g. ``received state=10 goal=1; rejected 2 (state=2)``."""
        rec = " ".join(f"{k}={v}" for k, v in sorted(self.received.items())) or "none"
        rej = " ".join(f"{k}={v}" for k, v in sorted(self.rejected.items()))
        return f"received {rec}; rejected {self.rejected_total}" + (f" ({rej})" if rej else "")


class PlannerNode:
    """Plans on the inputs it receives and publishes the plan and, if it owns one, the map."""

    def __init__(
        self,
        session: zenoh.Session,
        replanner: Replanner,
        schemas: msgs.SchemaSet,
        robot: str = "hrp2",
        world_map: WorldMap | None = None,
        goal: Pose | None = None,
        publish_period: float = 1.0,
        status_period: float = 10.0,
        tick: float = 0.05,
    ):
        self.session = session
        self.replanner = replanner
        self.schemas = schemas
        self.prefix = f"footfall/{robot}"
        self.world_map = world_map
        self.publish_period = publish_period
        self.status_period = status_period
        self.tick = tick
        self.counters = Counters()
        self.headers = msgs.Headers()
        self._owns_map = world_map is not None
        self._goal_to_publish = goal
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._pose: Pose | None = None
        self._goal: Pose | None = goal
        self._obstacles: Obstacles | None = world_map.obstacles if world_map else None
        self._controller_seen = False
        self._failure_published: str | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscribers: list[zenoh.Subscriber] = []

    def key(self, topic: str) -> str:
        """The key expression of ``topic``."""
        return f"{self.prefix}/{topic}"

    def start(self) -> None:
        """Declare the publishers and subscribers."""
        for topic in ("goal", "plan/waypoints", "map/obstacles"):
            self._publishers[topic] = self.session.declare_publisher(self.key(topic), encoding=zenoh.Encoding.APPLICATION_JSON)
        remote = zenoh.Locality.REMOTE
        self._subscribers = [
            self.session.declare_subscriber(self.key("state"), self._callback("state", self._on_state)),
            self.session.declare_subscriber(
                self.key("goal"), self._callback("goal", self._on_goal), allowed_origin=remote
            ),
            self.session.declare_subscriber(
                self.key("map/obstacles"), self._callback("map/obstacles", self._on_map), allowed_origin=remote
            ),
        ]
        log.info("planner node on %s/{state,goal,map/obstacles} -> plan/waypoints", self.prefix)

    def close(self) -> None:
        """Undeclare every subscriber and publisher."""
        for sub in self._subscribers:
            sub.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._subscribers, self._publishers = [], {}
        log.info("planner node stopped: %s; %d replans", self.counters.summary(), self.replanner.replans)

    def _callback(self, topic: str, handle):
        schema = msgs.TOPIC_SCHEMAS[topic]

        def callback(sample: zenoh.Sample) -> None:
            try:
                message = self.schemas.decode(schema, sample.payload.to_bytes())
                handle(message)
            except (msgs.MessageError, ValueError, KeyError, TypeError) as e:
                self._reject(topic, str(e))
                return
            with self._lock:
                self.counters.received[topic] = self.counters.received.get(topic, 0) + 1

        return callback

    def _reject(self, topic: str, reason: str) -> None:
        with self._lock:
            n = self.counters.rejected.get(topic, 0) + 1
            self.counters.rejected[topic] = n
            total = self.counters.rejected_total
        if n <= LOGGED_REJECTIONS_PER_TOPIC or n % 100 == 0:
            log.warning("rejected message on %s: %s (rejected: %d on this topic, %d total)", self.key(topic), reason, n, total)

    def _on_state(self, message: dict) -> None:
        pose = msgs.pose_from_state(message)
        with self._lock:
            self._pose = pose
            first = not self._controller_seen
            self._controller_seen = True
        if first:
            log.info("controller seen: robot at (%.2f, %.2f, %.2f)", pose.x, pose.y, pose.yaw)
            self._wake.set()

    def _on_goal(self, message: dict) -> None:
        goal = msgs.goal_from_message(message)
        with self._lock:
            self._goal = goal
        self._wake.set()

    def _on_map(self, message: dict) -> None:
        obstacles = msgs.obstacles_from_message(message)
        with self._lock:
            self._obstacles = obstacles
        self._wake.set()

    def _publish(self, topic: str, message: dict) -> None:
        self._publishers[topic].put(self.schemas.encode(msgs.TOPIC_SCHEMAS[topic], message))

    def _publish_waypoints(self) -> None:
        goal = self.replanner.goal
        if goal is not None:
            plan = self.replanner.plan
            self._publish("plan/waypoints", msgs.waypoints_message(goal, plan, self.headers.next("plan/waypoints")))

    def _publish_map(self) -> None:
        if self._owns_map and self.world_map is not None:
            self._publish("map/obstacles", msgs.obstacle_map_message(self.world_map.obstacles, self.headers.next("map/obstacles")))

    def step(self, now: float) -> None:
        """Apply the newest inputs, publish the goal once the controller is seen, replan if due."""
        with self._lock:
            pose, goal, obstacles, seen = self._pose, self._goal, self._obstacles, self._controller_seen
        if obstacles is not None and obstacles != self.replanner.obstacles:
            if self._owns_map and self.world_map is not None and obstacles != self.world_map.obstacles:
                log.warning("adopting the obstacle map published by another node; no longer publishing %s", self.world_map.name)
                self._owns_map = False
            if self.replanner.set_obstacles(obstacles):
                log.info("map: %d circles, %d polygons", len(obstacles.circles), len(obstacles.polygons))
        if goal is not None and self.replanner.set_goal(goal):
            log.info("goal: (%.2f, %.2f, %.2f)", goal.x, goal.y, goal.yaw)
        if pose is not None:
            self.replanner.set_pose(pose)
        if self._goal_to_publish is not None and seen:
            self._publish("goal", msgs.goal_message(self._goal_to_publish, self.headers.next("goal")))
            log.info("published goal (%.2f, %.2f, %.2f)", self._goal_to_publish.x, self._goal_to_publish.y, self._goal_to_publish.yaw)
            self._goal_to_publish = None
        reason = self.replanner.pending
        try:
            plan = self.replanner.update(now)
        except PlanningError as e:
            if self._failure_published != str(e):
                log.error("planning failed (%s): %s; publishing an empty waypoint list", reason, e)
                self._publish_waypoints()
                self._failure_published = str(e)
            return
        if plan is not None:
            self._failure_published = None
            for note in plan.notes:
                log.warning("%s", note)
            self._publish_waypoints()

    def run(self, stop: threading.Event) -> None:
        """Loop until ``stop`` is set: step, and publish the map, plan and status periodically."""
        next_publish = next_status = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            self.step(now)
            if now >= next_publish:
                self._publish_map()
                if self.replanner.plan is not None or self.replanner.last_error:
                    self._publish_waypoints()
                next_publish = now + self.publish_period
            if now >= next_status:
                self.log_status()
                next_status = now + self.status_period
            self._wake.wait(self.tick)
            self._wake.clear()

    def log_status(self) -> None:
        """Log the counters and the plan's state on one line."""
        r = self.replanner
        if r.plan is not None:
            state = f"plan {len(r.plan.waypoints)} waypoints, {r.plan.length:.2f} m, deviation {r.deviation():.2f} m"
        elif r.last_error:
            state = f"no plan: {r.last_error}"
        else:
            missing = [n for n, v in (("map", r.obstacles), ("goal", r.goal), ("state", r.pose)) if v is None]
            state = "waiting for " + ", ".join(missing) if missing else "no plan yet"
        log.info("status: %s; %d replans; %s", self.counters.summary(), r.replans, state)

