"""The engine's state: every quantity that changes during a run, in one object.

:class:`EngineState` is what the engine's components act on (the propagator :mod:`sim.engine.advance`, the
manoeuvre executor :mod:`sim.engine.burns`, the observer :mod:`sim.engine.observe`, the scheduler
:mod:`sim.engine.simulation`) and what a checkpoint saves and restores whole (:mod:`sim.engine.checkpoint`
iterates its fields). Each field says, in its metadata, how it is saved (``codec``):

==========  ==============================================================================================
codec       saved as
==========  ==============================================================================================
fleet       the fleet's dynamic arrays (:attr:`sim.engine.fleet.Fleet.DYNAMIC`)
int         a JSON integer
array       one array
arrays      one array per field of a dataclass of per-satellite arrays
json        JSON (``dict`` with integer keys: the keys as text)
pairs       a sorted JSON list of pairs (a ``set`` of tuples)
queue       the event queue in pop order (:meth:`sim.engine.events.EventQueue.snapshot`)
rngs        the bit-generator state of every generator of a dataclass of per-satellite generator lists
handle      ``get_state()`` of an object that has it (the policy), restored by its ``set_state``
handles     the same for each object of a sequence (the tasks)
==========  ==============================================================================================

Adding state to the engine is adding a field here (with its codec); the checkpoint follows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.engine.events import EventQueue
from sim.engine.fleet import Fleet
from sim.forces.atmosphere import LocalFit


def _codec(name: str, **kw):
    return field(metadata={"codec": name}, **kw)


@dataclass(frozen=True)
class DensityFits(LocalFit):
    """The fleet's current density fits: the atmosphere's :class:`sim.forces.atmosphere.LocalFit` of every
    satellite (``ln rho = c0 + c1 dh + c2 dh^2``, ``dh = h - h_ref_m``, over ``[valid_lo_m, valid_hi_m]`` of
    altitude), each valid until its own ``valid_until_s`` (s since the epoch); refreshed when a satellite
    leaves either. Shapes (n,); the arrays are updated in place (refits, :meth:`expire`, checkpoint restore)."""

    valid_until_s: np.ndarray

    @staticmethod
    def empty(n: int) -> DensityFits:
        """No fit yet (every satellite's is stale)."""
        fits = DensityFits(*(np.full(n, np.nan) for _ in range(7)))
        fits.valid_until_s[:] = -np.inf
        return fits

    def expire(self, idx=slice(None)) -> None:
        """Make the fits of satellites ``idx`` (default: all) stale: redone at their next step."""
        self.valid_until_s[idx] = -np.inf


@dataclass
class BurnsInProgress:
    """Finite burns in progress: thrust, mass flow and start of each burning satellite's burn. Shapes (n,).

    The thrust is given in RTN (``thrust_r_n`` ...) or inertial (``thrust_x_n`` ...) components, the others
    zero, as the burn's attitude says. ``t0_ns`` is held as float64, as it always has been (so the finite-burn
    rows of the tables do not change; exact to the nanosecond for 104 days of run).
    """

    burning: np.ndarray
    thrust_r_n: np.ndarray
    thrust_t_n: np.ndarray
    thrust_n_n: np.ndarray
    thrust_x_n: np.ndarray
    thrust_y_n: np.ndarray
    thrust_z_n: np.ndarray
    mdot_kgps: np.ndarray
    mass0_kg: np.ndarray
    t0_ns: np.ndarray

    @staticmethod
    def none(n: int) -> BurnsInProgress:
        """No satellite burning."""
        return BurnsInProgress(np.zeros(n, dtype=bool), *(np.zeros(n) for _ in range(9)))


@dataclass
class RandomStreams:
    """Each satellite's own random generators (lists of n): execution errors, navigation noise and faults,
    spawned from the run seed so that a satellite's draws do not depend on the others'."""

    execution: list[np.random.Generator]
    navigation: list[np.random.Generator]
    faults: list[np.random.Generator]

    @staticmethod
    def spawn(seed: int, n: int) -> RandomStreams:
        """The streams of ``n`` satellites from the run seed (three children of each satellite's child)."""
        streams = [s.spawn(3) for s in np.random.SeedSequence(seed).spawn(n)]  # per satellite: exec, nav, faults
        return RandomStreams([np.random.default_rng(c[0]) for c in streams],
                             [np.random.default_rng(c[1]) for c in streams],
                             [np.random.default_rng(c[2]) for c in streams])


@dataclass
class EngineState:
    """Everything that changes during a run (see the module docstring for how each field is saved).

    Attributes
    ----------
    fleet : the satellites (positions, masses, status, Δv counters).
    t_ns : the engine's clock, ns since the epoch (the time of the event being handled).
    t_sat_ns : each satellite's own clock, ns (n,): satellites are advanced separately between fleet-wide events.
    n_samples : samples taken so far (checkpoints are every ``checkpoint_every_samples``).
    queue : the scheduled events.
    fits : density fits per satellite.
    burns : finite burns in progress.
    burn_rows : the plan row (kind, policy, attitude, duration_s ...) of each burning satellite's burn, by index.
    pending_until_ns : per satellite, the end of its last committed manoeuvre, ns (n,); -1 none.
    missed_done : one-shot missed-manoeuvre faults already spent, ``(sat_id, fault index)``.
    streams : per-satellite random generators.
    policy : the policy (its own state through ``get_state``/``set_state``).
    tasks : the periodic tasks (the same).
    """

    fleet: Fleet = _codec("fleet")
    t_ns: int = _codec("int")
    t_sat_ns: np.ndarray = _codec("array")
    n_samples: int = _codec("int")
    queue: EventQueue = _codec("queue")
    fits: DensityFits = _codec("arrays")
    burns: BurnsInProgress = _codec("arrays")
    burn_rows: dict[int, dict] = _codec("json")
    pending_until_ns: np.ndarray = _codec("array")
    missed_done: set[tuple[str, int]] = _codec("pairs")
    streams: RandomStreams = _codec("rngs")
    policy: object = _codec("handle")
    tasks: tuple = _codec("handles")

    @staticmethod
    def initial(fleet: Fleet, policy, tasks, seed: int) -> EngineState:
        """The state at the start of a run (clocks at the epoch, nothing scheduled)."""
        n = len(fleet)
        return EngineState(fleet=fleet, t_ns=0, t_sat_ns=np.zeros(n, dtype=np.int64), n_samples=0,
                           queue=EventQueue(), fits=DensityFits.empty(n), burns=BurnsInProgress.none(n),
                           burn_rows={}, pending_until_ns=np.full(n, -1, dtype=np.int64), missed_done=set(),
                           streams=RandomStreams.spawn(seed, n), policy=policy, tasks=tuple(tasks))
