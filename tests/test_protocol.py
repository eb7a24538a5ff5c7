"""Robots performing the communications of a plan over the in-memory network.

Most tests run every robot in one loop on a virtual clock (deterministic, fast
whatever the simulated delays); one runs each robot in its own thread with the
blocking helper. Every received message is checked against what the plan says
each robot must end up holding.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import pytest

from cavex.errors import ExecutiveError, UnknownRobot
from executive.comm.ledger import Ledger
from executive.comm.messages import MessageFactory
from executive.comm.phases import leaders, phase_of, plan_leaders, plan_positions
from executive.comm.protocol import Courier, StepExchange
from executive.comm.store import InformationStore, MapFragment
from executive.comm.transport import Faults, InMemoryNetwork, VirtualClock
from planner.files import load_plan, load_problem
from planner.plan import Communication, Plan
from planner.problem import MASTER, Problem
from tests.datafiles import spec_example

MISSION = "test-mission"


def example(name: str) -> tuple[Problem, Plan]:
    problem_file, plan_file = spec_example(name)
    return load_problem(problem_file), load_plan(plan_file)


def comm(t: int, sender: str, receiver: str, info: str) -> Communication:
    return Communication(t=t, sender=sender, receiver=receiver, info=info)


def own_data(robot: str, location: str) -> MapFragment:
    """What a robot knows at the start: the place it stands, reported as a fragment."""
    return MapFragment(robot=robot, locations=[{"id": location}], frontiers=[location])


def expected_holdings(robots: dict[str, str], masters: set[str], comms: list[Communication]) -> dict[str, set[str]]:
    """H_r(T) per spec section 3, computed from the plan alone."""
    held = {r: {r} | ({MASTER} if r in masters else set()) for r in robots}
    for c in comms:
        held[c.receiver].add(c.info)
    return held


@dataclass
class Team:
    """Robots on one in-memory network, driven step by step on a virtual clock."""

    robots: dict[str, str]  # robot -> start location
    masters: set[str]
    plan_payload: dict
    faults: Faults | None = None
    seed: int = 0
    resend: float = 0.4
    reach: object = None
    clock: VirtualClock = field(default_factory=VirtualClock)

    def __post_init__(self) -> None:
        self.net = InMemoryNetwork(self.faults, seed=self.seed, clock=self.clock, reach=self.reach)
        self.stores: dict[str, InformationStore] = {}
        self.couriers: dict[str, Courier] = {}
        self.transports = {}
        for r, loc in self.robots.items():
            store = InformationStore(r)
            store.add(r, own_data(r, loc))
            if r in self.masters:
                store.add(MASTER, self.plan_payload)
            self.stores[r] = store
            self.transports[r] = self.net.attach(r, mission=MISSION)
            self.couriers[r] = Courier(
                r, store, self.transports[r], mission=MISSION, require_master=bool(self.masters),
                clock=self.clock, resend_interval=self.resend,
            )

    def run(self, steps: list[dict], limit: float = 120.0, dt: float = 0.01) -> float:
        """Run steps (kwargs for Courier.begin, one dict per step); returns the virtual seconds taken.

        Each robot moves on to its next step as soon as its current one is done; at
        that moment every message it sent in the step must be held by its receiver.
        """
        at = {r: 0 for r in self.robots}
        for c in self.couriers.values():
            c.begin(0, **steps[0])
        finished: set[str] = set()
        while len(finished) < len(self.robots):
            self.net.deliver_due()
            for r, c in self.couriers.items():
                for msg in self.transports[r].drain():
                    c.on_message(msg)
            for r, c in self.couriers.items():
                c.poll()
                if r in finished or not c.done:
                    continue
                ex = c.current
                for receiver, label, _ in ex.outgoing:  # acked, hence held by the receiver
                    assert self.couriers[receiver].ledger.arrived(ex.step, r, label), (r, receiver, label)
                    assert self.stores[receiver].holds(label)
                for _sender, label, _ in ex.incoming:
                    assert self.stores[r].holds(label)
                if at[r] + 1 < len(steps):
                    at[r] += 1
                    c.begin(at[r], **steps[at[r]])
                else:
                    finished.add(r)
            if self.clock.now > limit:
                pending = {r: c.current.pending() for r, c in self.couriers.items() if not c.done}
                raise AssertionError(f"not done after {limit} virtual s: {pending}")
            self.clock.advance(dt)
        return self.clock.now

    def holdings(self) -> dict[str, set[str]]:
        return {r: set(s.labels()) for r, s in self.stores.items()}

    def total(self, name: str) -> int:
        return sum(getattr(c.stats(), name) for c in self.couriers.values())


def plan_steps(plan: Plan) -> list[dict]:
    return [
        {
            "communications": [c for c in plan.communications if c.t == t],
            "positions": plan_positions(plan, t),
            "leaders": plan_leaders(plan, t),
        }
        for t in range(plan.horizon + 1)
    ]


def team_for(problem: Problem, plan: Plan, **kw) -> Team:
    return Team({r.id: r.start for r in problem.robots}, set(problem.masters), plan.dump(), **kw)


# ----------------------------------------------------------------- spec examples
@pytest.mark.parametrize("name", ["fork-pre", "fork-post"])
def test_spec_plans_deliver_what_the_plan_says(name: str) -> None:
    problem, plan = example(name)
    team = team_for(problem, plan)
    team.run(plan_steps(plan))
    expected = expected_holdings(team.robots, team.masters, plan.communications)
    assert team.holdings() == expected
    assert team.total("resends") == 0 and team.total("duplicates") == 0
    assert team.total("received") == len(plan.communications)


@pytest.mark.parametrize("name", ["fork-pre", "fork-post"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_spec_plans_survive_delay_and_loss(name: str, seed: int) -> None:
    problem, plan = example(name)
    calm = team_for(problem, plan).run(plan_steps(plan))
    team = team_for(problem, plan, faults=Faults(delay_min=0.0, delay_max=0.3, loss=0.2), seed=seed)
    took = team.run(plan_steps(plan))
    assert team.holdings() == expected_holdings(team.robots, team.masters, plan.communications)
    assert took > calm
    assert team.total("received") == len(plan.communications)  # each applied once


def test_fork_post_base_merges_both_robots_maps() -> None:
    problem, plan = example("fork-post")
    team = team_for(problem, plan, faults=Faults(delay_max=0.2, loss=0.2), seed=5)
    team.run(plan_steps(plan))
    base = team.stores["base"]
    assert base.holding("r2").source == "r1"  # relayed by r1 at t=2
    assert base.open_frontiers() == ["0", "3", "4"]  # each robot reports where it stands
    assert base.merged_map().ids == ["0", "3", "4"]
    assert base.get("r2") == own_data("r2", "4").model_dump(mode="json", exclude_none=True)


def test_fork_pre_everyone_receives_the_plan_itself() -> None:
    problem, plan = example("fork-pre")
    team = team_for(problem, plan, faults=Faults(delay_max=0.3, loss=0.2), seed=9)
    team.run(plan_steps(plan))
    for r in ("r1", "r2"):
        assert team.stores[r].get(MASTER) == plan.dump()
        assert team.stores[r].holding(MASTER).source == "base"


# ---------------------------------------------------------- one step, many hops
# base@0 - r1@1 - r2@2 - r3,r4@3: the plan goes out along the chain and the data of
# r4 comes back to the base, all within step 0. Every robot but base must receive
# m before it may send; r3 relays r4's data, which it gets from r4 in PreIntCom.
CHAIN_ROBOTS = {"base": "0", "r1": "1", "r2": "2", "r3": "3", "r4": "3"}
CHAIN = [
    comm(0, "r1", "base", "r4"),  # listed backwards: the order must come from dependencies
    comm(0, "r2", "r1", "r4"),
    comm(0, "r3", "r2", "r4"),
    comm(0, "r4", "r3", "r4"),
    comm(0, "r3", "r4", "m"),
    comm(0, "r2", "r3", "m"),
    comm(0, "r1", "r2", "m"),
    comm(0, "base", "r1", "m"),
    comm(0, "r3", "r2", "r3"),
]


def chain_step() -> dict:
    return {"communications": CHAIN, "positions": CHAIN_ROBOTS, "leaders": leaders(CHAIN_ROBOTS)}


def test_relay_chain_within_one_step() -> None:
    team = Team(CHAIN_ROBOTS, {"base"}, {"plan": "chain"})
    team.run([chain_step()])
    assert team.holdings() == expected_holdings(CHAIN_ROBOTS, {"base"}, CHAIN)
    assert team.stores["base"].holding("r4").source == "r1"


@pytest.mark.parametrize("seed", range(4))
def test_relay_chain_with_faults_and_duplicates(seed: int) -> None:
    faults = Faults(delay_min=0.0, delay_max=0.3, loss=0.2, duplicate=0.3)
    team = Team(CHAIN_ROBOTS, {"base"}, {"plan": "chain"}, faults=faults, seed=seed)
    team.run([chain_step()])
    assert team.holdings() == expected_holdings(CHAIN_ROBOTS, {"base"}, CHAIN)
    assert team.total("received") == len(CHAIN)  # every planned message applied exactly once
    assert team.total("duplicates") > 0 and team.total("resends") > 0
    assert team.net.stats.duplicated > 0 and team.net.stats.lost > 0


def test_phases_deadlock_free_when_the_leader_needs_a_member_first() -> None:
    # a leads location s; b (at s) lacks m, which a sends in PostIntCom; b's label
    # must reach c across an edge through a (PreIntCom then ExtCom).
    robots = {"a": "s", "b": "s", "c": "u"}
    comms = [comm(0, "a", "b", "m"), comm(0, "b", "a", "b"), comm(0, "a", "c", "m"), comm(0, "a", "c", "b")]
    team = Team(robots, {"a"}, {"plan": 1}, faults=Faults(delay_max=0.1, loss=0.1), seed=3)
    team.run([{"communications": comms, "positions": robots}])
    assert team.holdings() == expected_holdings(robots, {"a"}, comms)


def test_a_robot_lacking_m_sends_nothing() -> None:
    robots = {"a": "s", "b": "s"}
    comms = [comm(0, "a", "b", "m"), comm(0, "b", "a", "b")]
    team = Team(robots, {"a"}, {"plan": 1}, reach=lambda s, r: (s, r) != ("a", "b"))
    for r in robots:
        team.couriers[r].begin(0, comms, positions=robots)
    for _ in range(300):
        team.clock.advance(0.01)
        team.net.deliver_due()
        for r, c in team.couriers.items():
            for msg in team.transports[r].drain():
                c.on_message(msg)
            c.poll()
    assert team.transports["b"].stats.sent == 0
    assert team.couriers["b"].current.pending() == [
        "send b to a (pre): waiting for m",
        "receive m from a (post): not arrived",
    ]
    assert team.couriers["a"].stats().resends >= 5


def test_no_master_needed_when_the_mission_is_not_consistent() -> None:
    robots = {"a": "s", "b": "t"}
    comms = [comm(0, "b", "a", "b")]
    team = Team(robots, set(), {})
    team.run([{"communications": comms, "positions": robots}])
    assert team.stores["a"].holds("b") and not team.stores["a"].holds(MASTER)


# ------------------------------------------------------------- acks and re-sends
def test_a_step_is_not_done_until_acknowledged() -> None:
    # acks from b to a never get through: a keeps re-sending and may not leave the step
    robots = {"a": "s", "b": "s"}
    team = Team(robots, set(), {}, reach=lambda s, r: (s, r) != ("b", "a"))
    comms = [comm(0, "a", "b", "a")]
    ex_a = team.couriers["a"].begin(0, comms, positions=robots)
    ex_b = team.couriers["b"].begin(0, comms, positions=robots)
    for _ in range(250):
        team.clock.advance(0.01)
        team.net.deliver_due()
        for r, c in team.couriers.items():
            for msg in team.transports[r].drain():
                c.on_message(msg)
            c.poll()
    assert ex_b.done and team.stores["b"].holds("a")
    assert not ex_a.done and not ex_a.phase_done("post")
    assert ex_a.stats.resends == 6  # 2.5 s at one send per 0.4 s
    assert ex_b.stats.duplicates == 6 and ex_b.stats.acks_sent == 7 and ex_b.stats.received == 1
    with pytest.raises(ExecutiveError, match=r"cannot begin step 1: step 0 is not done.*not acknowledged"):
        team.couriers["a"].begin(1, [])
    team.couriers["a"].begin(1, [], abandon=True)


def test_only_the_right_ack_counts() -> None:
    robots = {"a": "s", "b": "s"}
    team = Team(robots, set(), {})
    ex = team.couriers["a"].begin(0, [comm(0, "a", "b", "a")], positions=robots)
    team.net.flush()
    (msg,) = team.transports["b"].drain()  # intercepted: b never sees it
    fb = team.couriers["b"].factory
    ex.on_message(fb.ack(msg.model_copy(update={"seq": 99})))  # a never sent #99
    ex.on_message(MessageFactory(MISSION, "c").ack(msg))  # right message, wrong robot
    ex.on_message(MessageFactory("other", "b").ack(msg))  # another mission
    assert not ex.done and ex.stats.stale_acks == 2 and ex.stats.ignored == 1
    ex.on_message(fb.ack(msg))
    assert ex.done and ex.stats.acks_received == 1
    ex.on_message(fb.ack(msg))  # the ack of a re-send
    assert ex.stats.stale_acks == 3 and ex.stats.acks_received == 1


def test_future_step_messages_are_acked_applied_and_counted_later() -> None:
    robots = {"a": "s", "b": "t"}
    step0 = [comm(0, "a", "b", "a")]
    step1 = [comm(1, "b", "a", "b")]
    team = Team(robots, set(), {})
    a, b = team.couriers["a"], team.couriers["b"]
    a.begin(0, step0, positions=robots)
    b.begin(1, step1, positions=robots, abandon=True)  # b is a step ahead of a
    team.net.flush()
    for msg in team.transports["a"].drain():
        a.on_message(msg)  # b's step-1 message arrives while a is at step 0
    assert team.stores["a"].holds("b") and a.current.stats.other_step == 1
    assert a.current.stats.acks_sent == 1
    team.net.flush()
    for msg in team.transports["b"].drain():
        b.on_message(msg)
    assert b.current.done  # its only message is acked
    assert not a.current.done  # a's own step-0 message went to b, which was past step 0
    team.net.flush()
    for msg in team.transports["a"].drain():
        a.on_message(msg)
    assert team.stores["b"].holds("a")  # b acked and applied a's late message
    assert a.current.done
    a.begin(1, step1, positions=robots)
    assert a.current.done  # the early step-1 message counts as arrived
    assert a.current.stats.received == 0


def test_plain_exchanges_share_numbering_and_memory_per_transport() -> None:
    # Without a Courier: a fresh StepExchange per step, no factory or ledger given.
    # c cannot reach a for the first second, so a is stuck at step 0 while b, done,
    # sends its step-1 message early; a must still count it at step 1.
    clock = VirtualClock()
    net = InMemoryNetwork(clock=clock, reach=lambda s, r: (s, r) != ("c", "a") or clock.now > 1.0)
    robots = "abc"
    stores = {r: InformationStore(r) for r in robots}
    for r, s in stores.items():
        s.add(r)
    tr = {r: net.attach(r, mission=MISSION) for r in robots}
    steps = [
        [comm(0, "a", "b", "a"), comm(0, "c", "a", "c")],
        [comm(1, "b", "a", "b")],
        [comm(2, "a", "b", "c")],
    ]

    # each robot's steps share its factory (sequence numbers) and ledger, as its Courier's do
    own = {r: (MessageFactory(MISSION, r, clock=clock), Ledger()) for r in robots}

    def exchange(r: str, t: int) -> StepExchange:
        factory, ledger = own[r]
        return StepExchange(r, t, steps[t], stores[r], tr[r], require_master=False, clock=clock, resend_interval=0.3,
                            factory=factory, ledger=ledger)

    ex = {r: exchange(r, 0) for r in robots}
    history = {r: [ex[r]] for r in robots}
    for _ in range(500):
        net.deliver_due(clock.advance(0.01))
        for r in robots:
            for msg in tr[r].drain():
                ex[r].on_message(msg)
            ex[r].poll()
            if ex[r].done and ex[r].t < 2:
                ex[r] = exchange(r, ex[r].t + 1)
                history[r].append(ex[r])
        if all(e.t == 2 and e.done for e in ex.values()):
            break
    assert all(e.t == 2 and e.done for e in ex.values()), {r: e.pending() for r, e in ex.items()}
    a0, a1, _ = history["a"]
    assert a0.stats.other_step == 1 and a1.stats.received == 0  # b's step-1 message came during step 0
    assert stores["b"].holding("c").source == "a"
    assert a0.factory is a1.factory and a0.ledger is a1.ledger


def test_messages_before_the_first_step_are_served() -> None:
    robots = {"a": "s", "b": "s"}
    team = Team(robots, set(), {})
    team.couriers["a"].begin(0, [comm(0, "a", "b", "a")], positions=robots)
    team.net.flush()
    for msg in team.transports["b"].drain():
        team.couriers["b"].on_message(msg)  # b has not begun any step
    assert team.stores["b"].holds("a") and team.couriers["b"].idle_stats.acks_sent == 1
    team.net.flush()
    for msg in team.transports["a"].drain():
        team.couriers["a"].on_message(msg)
    assert team.couriers["a"].done


# -------------------------------------------------------------------- threaded
def test_robots_in_threads_with_the_blocking_helper() -> None:
    problem, plan = example("fork-post")
    net = InMemoryNetwork(Faults(delay_min=0.0, delay_max=0.02, loss=0.2), seed=11).start()
    stores = {}
    errors: list[BaseException] = []
    finished = threading.Barrier(len(problem.robots) + 1)
    stop = threading.Event()

    def robot(rid: str, start: str) -> None:
        try:
            store = stores[rid] = InformationStore(rid)
            store.add(rid, own_data(rid, start))
            store.add(MASTER, plan.dump())  # every robot of fork-post is a master
            transport = net.attach(rid, mission=MISSION)
            courier = Courier(rid, store, transport, mission=MISSION, require_master=True, resend_interval=0.03)
            for t in range(plan.horizon + 1):
                ex = courier.begin_plan(plan, t)
                assert ex.run_until_done(timeout=60.0), ex.pending()  # generous: CI's load; done in well under a second
            finished.wait(timeout=120)
            while not stop.is_set():  # keep acking re-sends until everyone is through
                msg = transport.recv(timeout=0.01)
                if msg is not None:
                    courier.on_message(msg)
        except BaseException as exc:  # reported in the main thread
            errors.append(exc)
            finished.abort()

    threads = [threading.Thread(target=robot, args=(r.id, r.start)) for r in problem.robots]
    for th in threads:
        th.start()
    try:
        finished.wait(timeout=120)
    finally:
        stop.set()
        for th in threads:
            th.join(timeout=5)
        net.close()
    assert not errors, errors
    expected = expected_holdings({r.id: r.start for r in problem.robots}, set(problem.masters), plan.communications)
    assert {r: set(s.labels()) for r, s in stores.items()} == expected


def test_couriers_fed_by_receive_callbacks() -> None:
    problem, plan = example("fork-pre")
    with InMemoryNetwork(Faults(delay_max=0.01, loss=0.2, duplicate=0.2), seed=4).start() as net:
        couriers = {}
        for r in problem.robots:
            store = InformationStore(r.id)
            store.add(r.id, own_data(r.id, r.start))
            if r.id in problem.masters:
                store.add(MASTER, plan.dump())
            transport = net.attach(r.id, mission=MISSION)
            couriers[r.id] = Courier(r.id, store, transport, mission=MISSION, require_master=True, resend_interval=0.02)
            transport.on_receive(couriers[r.id].on_message)  # delivered on the network's thread
        for t in range(plan.horizon + 1):
            for c in couriers.values():
                c.begin_plan(plan, t)
            deadline = time.monotonic() + 5
            while not all(c.done for c in couriers.values()) and time.monotonic() < deadline:
                for c in couriers.values():
                    c.poll()
                time.sleep(0.005)
            assert all(c.done for c in couriers.values()), {r: c.current.pending() for r, c in couriers.items()}
        held = {r: set(c.store.labels()) for r, c in couriers.items()}
        assert all(c.transport.stats.callback_errors == 0 for c in couriers.values())
    assert held == expected_holdings({r.id: r.start for r in problem.robots}, set(problem.masters), plan.communications)


# ---------------------------------------------------------------- helpers
def test_leaders_are_lowest_id_unless_named() -> None:
    positions = {"r2": "0", "base": "0", "r1": "1", "r10": "1"}
    assert leaders(positions) == {"0": "base", "1": "r1"}
    assert leaders(positions, {"0": "r2"}) == {"0": "r2", "1": "r1"}
    with pytest.raises(ExecutiveError, match="names 'r1' leader of location '0', but 'r1' is at '1'"):
        leaders(positions, {"0": "r1"})


def test_phases_of_the_spec_examples() -> None:
    _, pre = example("fork-pre")
    pos = plan_positions(pre, 0)
    assert plan_leaders(pre, 0) == {"0": "base"}
    assert [phase_of(c, pos, plan_leaders(pre, 0)) for c in pre.communications] == ["post", "post"]
    _, post = example("fork-post")
    assert {phase_of(c, plan_positions(post, c.t), plan_leaders(post, c.t)) for c in post.communications} == {"ext"}
    named = pre.model_copy(update={"leaders": {"0": {"0": "r2"}}})
    lead = plan_leaders(named, 0)
    assert [phase_of(c, pos, lead) for c in pre.communications] == ["post", "pre"]
    with pytest.raises(UnknownRobot, match="ghost"):
        phase_of(comm(0, "ghost", "r1", "m"), pos, lead)


def test_sends_go_out_in_phase_order() -> None:
    robots = {"L": "s", "b": "s", "c": "u"}
    comms = [comm(0, "L", "b", "L"), comm(0, "L", "c", "L")]  # post listed before ext
    team = Team(robots, set(), {})
    ex = team.couriers["L"].begin(0, comms, positions=robots)
    assert ex.outgoing == [("c", "L", "ext"), ("b", "L", "post")]
    team.net.flush()
    (to_c,), (to_b,) = team.transports["c"].drain(), team.transports["b"].drain()
    assert to_c.seq < to_b.seq


def test_bad_step_communications_are_rejected() -> None:
    store = InformationStore("a")
    net = InMemoryNetwork()
    tr = net.attach("a", mission=MISSION)
    with pytest.raises(ExecutiveError, match="is of step 1, not 0"):
        StepExchange("a", 0, [comm(1, "a", "b", "a")], store, tr, require_master=False)
    with pytest.raises(ExecutiveError, match="to itself"):
        StepExchange("a", 0, [comm(0, "a", "a", "a")], store, tr, require_master=False)
    with pytest.raises(ExecutiveError, match="no mission id"):
        StepExchange("a", 0, [], store, net.attach("b"), require_master=False)
    with pytest.raises(ExecutiveError, match="transport of 'c'"):
        StepExchange("a", 0, [], store, net.attach("c", mission=MISSION), require_master=False)


def test_exchange_for_a_plan_step() -> None:
    _problem, plan = example("fork-pre")
    net = InMemoryNetwork()
    store = InformationStore("base")
    ex = StepExchange.for_plan("base", plan, 0, store, net.attach("base", mission=MISSION), require_master=True)
    assert ex.outgoing == [("r1", "m", "post"), ("r2", "m", "post")] and ex.incoming == []
    ex.poll()
    assert ex.pending() == ["send m to r1 (post): waiting for m", "send m to r2 (post): waiting for m"]
    assert net.in_flight == 0  # base does not hold m in this store: nothing goes out
    with pytest.raises(ExecutiveError, match="outside the plan"):
        StepExchange.for_plan("base", plan, 4, store, ex.transport, require_master=True)
