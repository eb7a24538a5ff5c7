"""The information-consistent planning MILP (pulp, solved by HiGHS or CBC).

Formulation
-----------
Robots are modelled one by one: binary moves ``x[r, u, w, t]`` on the
mobility arcs (and waits) of a time-expanded graph pruned by
:mod:`planner.reach`; positions are sums of moves.  Information is modelled
per location (as the reference toolbox does, but with our own variables):
``G[b, v, t] = 1`` when label ``b`` is at location ``v`` after the
communications of step ``t``, shared by every robot there.  With
``same_location_comm_cost == 0`` this is exact for the robot-level semantics
of the spec, because robots at one location can hand each other anything for
free, and a robot lacking ``m`` can first be handed ``m``.

- ``b`` is at ``v`` only if a robot that always holds it stands there (its
  source robot, or a master for ``m``), a robot carried it along the arc it
  took (``q``), or it crossed a communication arc in this step (``y``, binary,
  charged the arc's cost once: cost is per message).
- Relay chains within one step are acyclic: a single-commodity flow per label
  and step must reach every location that got ``b`` over the air from a
  location that had it before the step.
- Information consistency: ``b != m`` is shared at ``v`` only where ``m`` is
  (a robot lacking ``m`` may not send), and a robot leaves ``v`` only if ``m``
  is at ``v``.  A non-master connectivity sink may also receive a label over a
  communication arc while it still lacks ``m`` (``d``), the one case where
  robot-level holdings differ from the location's.  When every robot is a
  master, ``m`` is not modelled at all.
- Chain of custody: per sink and label, one unit of flow from the source to
  the sink along carries and relays.  The copy's path is chosen so that each
  robot takes custody once; so it arrives at a location at most once per
  robot stay there (entries), and riding with the source and with a carrier
  on the same move share that move's capacity.  These keep the LP relaxation
  from moving a label by fractions of robots that meet in instalments.
- Frontier reward with decreasing marginal reward: ``w[f, k]`` = "the k-th
  explorer at f counts", only where ``m`` is when masters are given.
- Collision rule 7 with "never left its start" indicators.
- Symmetry: interchangeable robots are ordered by their final location.

The model (:mod:`planner.milp.model`) builds the moves itself; the information families are
:mod:`planner.milp.information`, custody and cuts :mod:`planner.milp.custody`, frontier rewards,
collisions and symmetry :mod:`planner.milp.placement`.

The node-level solution is turned into robot-level, leader-to-leader messages
by :mod:`planner.milp.extract`, and the result is verified by the independent
checker before it is returned. The entry points (build the model at a
horizon, or search the horizon and solve) are :mod:`planner.milp.horizon`;
the solvers it drives through pulp (HiGHS with MIP starts, CBC) are
:mod:`planner.milp.solvers`.
"""

from planner.milp.horizon import build_model, solve
from planner.milp.model import PlanningModel
from planner.milp.solution import NodeSolution
from planner.milp.solvers import SOLVERS

__all__ = ["SOLVERS", "NodeSolution", "PlanningModel", "build_model", "solve"]
