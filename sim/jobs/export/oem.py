"""OEM segments of a run that other tools can interpolate (``keepsim export --oem``).

A reader of an OEM (Orekit's ``OemParser``, GMAT, STK) interpolates between its nodes with the declared
``INTERPOLATION = HERMITE`` on ``INTERPOLATION_DEGREE + 1`` nodes around the requested time (positions and
velocities). This module builds segments for which that interpolation is within a stated tolerance of the
run's trajectory, or refuses:

- **Segments cover the span.** One segment per coast arc; an arc ends *at* the next executed impulse with the
  pre-burn state there and the next arc starts at the burn with the post-burn state, so no reader
  interpolates across a velocity jump and no interval around a burn is left uncovered. States at a burn epoch
  that the run did not sample are propagated from the nearer sample (point mass and the run's zonals, DOP853)
  with the constant RTN acceleration that joins the two samples around the burn through its executed dv
  (:func:`residual_acceleration_rtn`): the run's drag (and Sun, Moon, radiation pressure), measured on its own
  states, so the export needs no atmosphere. The other side of the burn is that state with the executed dv,
  so both agree exactly. Against the run's own trajectory (a 10 s run as truth; 400 km, 10 m^2 / 260 kg,
  exponential atmosphere) the burn-epoch states are within 0.24 mm from samples 300 s apart (the default
  step) and 1 um from samples 60 s apart; under gravity alone, as before, they were 73 mm and 1.1 mm off.
  Two burns between the same two samples fall back to gravity alone.
- **Enough nodes.** Every segment has at least two states (a short arc between close burns gets propagated
  nodes), so no reader fails with too few neighbours.
- **Stated accuracy.** For each segment the number of nodes (2..8, degree 1..7) is the smallest whose Hermite
  interpolation error, estimated on the osculating Kepler orbit of the segment's first state at the
  segment's largest node spacing (every interval of a grid over one orbit, edge intervals included), is
  within ``tolerance_m / ESTIMATE_MARGIN``; when even 8 nodes cannot reach it the export is refused with the
  largest sample step that would. Checked against Orekit's interpolation of exported files
  (``tests/io/test_ccsds_roundtrip.py``, 400 km, drag, burns; run sampled at 60 s, exported at 300 s): worst
  0.12 m for the default 1 m (0.045 m on coast arcs); for 1 cm, 5.4 mm next to burns (7.6 mm when the burn
  states were propagated without drag; coast arcs 0.5 mm). A run sampled at 300 s, exported at the default
  1 m, interpolates in Orekit to 45 mm of its 10 s twin (82 mm without the residual acceleration).

Shapes: states ``(n, 6)`` in m and m/s, times int64 ns after the scenario epoch.
"""

from __future__ import annotations

import math

import numpy as np

from sim.core.constants import EARTH_J2, EARTH_MU_M3PS2, EARTH_RE_M, EarthModel
from sim.core.errors import KeepsimError
from sim.forces.gravity import acceleration_eci_mps2
from sim.io.imports import hermite_interpolate
from sim.kernels.elements import cartesian_to_keplerian, keplerian_to_cartesian, mean_motion_radps
from sim.kernels.frames import rtn_to_eci

__all__ = ["DEFAULT_TOLERANCE_M", "ESTIMATE_MARGIN", "MAX_NODES", "MIN_FIT_GAP_S", "accurate_arc", "arc_nodes",
           "burn_impulses", "choose_nodes", "hermite_error_m", "max_step_s", "propagate_gravity",
           "residual_acceleration_rtn", "thin_arc"]

#: Default interpolation tolerance of exported OEMs, m (position, between nodes).
DEFAULT_TOLERANCE_M = 1.0
#: Most nodes per interpolation (INTERPOLATION_DEGREE = nodes - 1 <= 7, the common reader default).
MAX_NODES = 8
#: The estimate must be within tolerance / ESTIMATE_MARGIN: Orekit's error on real runs (J2, drag, burns at
#: arbitrary times, uneven node spacing next to them) was found up to 2.8 times the Kepler estimate.
ESTIMATE_MARGIN = 4.0
#: Shortest gap between two samples over which the residual acceleration around a burn is fitted, s: over a
#: shorter one the run's drag moves a state by < 0.1 mm (400 km, 10 m^2 / 260 kg), and the fit would only
#: absorb the run's integration noise.
MIN_FIT_GAP_S = 10.0


def propagate_gravity(state: np.ndarray, dt_s: float, zonals_max_degree: int = 2, j2: bool = True,
                      accel_rtn_mps2: np.ndarray | None = None) -> np.ndarray:
    """State (6,) after ``dt_s`` (either sign) under point mass + J2..J``zonals_max_degree`` (the run's
    ``[force_model]``; ``j2=False``: point mass) plus ``accel_rtn_mps2`` (3,), m/s^2, constant in the moving RTN
    frame (the rest of the run's forces, drag above all, fitted by :func:`residual_acceleration_rtn`; None:
    none), DOP853 at rtol 1e-12."""
    from scipy.integrate import solve_ivp

    zonals = EarthModel().with_zonals(int(zonals_max_degree)).zonals if j2 else {}
    jj = EARTH_J2 if j2 else 0.0
    s0 = np.asarray(state, dtype=float)
    if dt_s == 0:
        return s0.copy()
    extra = None if accel_rtn_mps2 is None else np.asarray(accel_rtn_mps2, dtype=float)

    def rhs(_t, y):
        acc = acceleration_eci_mps2(y[:3], EARTH_MU_M3PS2, EARTH_RE_M, jj, zonals)
        return np.concatenate([y[3:], acc if extra is None else acc + _dv_eci(y, extra)])

    sol = solve_ivp(rhs, (0.0, float(dt_s)), s0, method="DOP853", rtol=1e-12, atol=1e-9)
    return sol.y[:, -1]


def _kepler_states(state: np.ndarray, t_s: np.ndarray, mu: float) -> np.ndarray:
    kep = np.asarray(cartesian_to_keplerian(np.asarray(state, dtype=float), mu), dtype=float)
    els = np.repeat(kep[None, :], t_s.size, axis=0)
    els[:, 5] = kep[5] + mean_motion_radps(kep[0], mu) * t_s
    return np.asarray(keplerian_to_cartesian(els, mu))


def hermite_error_m(state: np.ndarray, step_s: float, nodes: int, mu_m3ps2: float | None = None) -> float:
    """Largest position error, m, of Hermite interpolation on ``nodes`` nodes spaced ``step_s`` apart, at the
    midpoints of every interval of a grid over one orbit of ``state``'s osculating Kepler orbit (the nodes are
    chosen around each midpoint as a reader does, clamped at the grid's ends, so edge intervals count)."""

    mu = EARTH_MU_M3PS2 if mu_m3ps2 is None else mu_m3ps2
    r = np.linalg.norm(state[:3])
    energy = 0.5 * float(np.dot(state[3:], state[3:])) - mu / r
    if energy >= 0:
        raise ValueError(f"state is not on a bound orbit (specific energy {energy:.3g} J/kg >= 0)")
    period_s = 2.0 * math.pi * math.sqrt((-mu / (2.0 * energy)) ** 3 / mu)
    m = max(int(math.ceil(period_s / step_s)) + 1, nodes + 1)
    m = min(m, 4000)
    t = np.arange(m + 1) * float(step_s)
    truth_nodes = _kepler_states(state, t, mu)
    mids = t[:-1] + 0.5 * step_s
    truth_mid = _kepler_states(state, mids, mu)
    worst = 0.0
    for j, x in enumerate(mids):
        lo = int(min(max(j + 1 - nodes // 2, 0), t.size - nodes))
        sl = slice(lo, lo + nodes)
        p, _ = hermite_interpolate(t[sl] - t[lo], truth_nodes[sl, :3], truth_nodes[sl, 3:], x - t[lo])
        worst = max(worst, float(np.linalg.norm(p - truth_mid[j, :3])))
    return worst


def choose_nodes(state: np.ndarray, step_s: float, tolerance_m: float, available: int) -> tuple[int | None, float]:
    """Fewest nodes (2..min(:data:`MAX_NODES`, available)) meeting ``tolerance_m``: ``(nodes, error_m)``, or
    ``(None, best error_m)`` when none does."""
    best = math.inf
    for n in range(2, min(MAX_NODES, available) + 1):
        err = hermite_error_m(state, step_s, n)
        if err <= tolerance_m:
            return n, err
        best = min(best, err)
    return None, best


def max_step_s(state: np.ndarray, tolerance_m: float, nodes: int = MAX_NODES) -> float:
    """Largest node spacing, s (to 1 %), whose :func:`hermite_error_m` with ``nodes`` is within ``tolerance_m``."""
    lo, hi = 1.0, 7200.0
    if hermite_error_m(state, lo, nodes) > tolerance_m:
        return lo
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if hermite_error_m(state, mid, nodes) <= tolerance_m else (lo, mid)
    return lo


def _dv_eci(pre: np.ndarray, dv_rtn: np.ndarray) -> np.ndarray:
    return np.asarray(rtn_to_eci(np.asarray(dv_rtn, dtype=float), pre), dtype=float)


def _across_burn(x0: np.ndarray, tau1_s: float, tau2_s: float, dv_rtn: np.ndarray, accel_rtn: np.ndarray,
                 propagate) -> np.ndarray:
    """State (6,) ``tau1_s`` after ``x0``, through an impulse ``dv_rtn`` there, and ``tau2_s`` on."""
    pre = propagate(x0, tau1_s, accel_rtn_mps2=accel_rtn)
    post = pre.copy()
    post[3:] += _dv_eci(pre, dv_rtn)
    return propagate(post, tau2_s, accel_rtn_mps2=accel_rtn)


def residual_acceleration_rtn(x0: np.ndarray, x1: np.ndarray, tau1_s: float, tau2_s: float, dv_rtn: np.ndarray,
                              propagate=propagate_gravity) -> np.ndarray:
    """The constant RTN acceleration (3,), m/s^2, that takes the run's sample ``x0`` through the impulse
    ``dv_rtn`` (m/s, ``tau1_s`` later) onto the position of its next sample ``x1`` (``tau2_s`` after the burn).

    What the export's gravity model leaves out (the run's drag, and its Sun, Moon and radiation pressure when
    they are on) acts on the satellite over the gap between the two samples; over a gap much shorter than an
    orbit it is close to a constant acceleration in the RTN frame (drag: mostly -T). Solved by Newton's method
    on the end position (the map is linear in the acceleration to ~(n dt)^2; Jacobian by finite differences
    of 1e-6 m/s^2, two iterations). ``propagate(state, dt_s, accel_rtn_mps2)`` as :func:`propagate_gravity`.
    """
    accel = np.zeros(3)
    h = 1e-6
    for _ in range(2):
        end = _across_burn(x0, tau1_s, tau2_s, dv_rtn, accel, propagate)[:3]
        jac = np.column_stack([(_across_burn(x0, tau1_s, tau2_s, dv_rtn, accel + h * e, propagate)[:3] - end) / h
                               for e in np.eye(3)])
        accel = accel - np.linalg.solve(jac, end - np.asarray(x1[:3], dtype=float))
    return accel


def _burn_states(t_ns: np.ndarray, state: np.ndarray, k: int, tb: int, dv: np.ndarray, alone: bool,
                 propagate) -> tuple[np.ndarray, np.ndarray]:
    """``(pre, post)`` states at a burn ``tb`` between samples ``k - 1`` and ``k``, propagated from the nearer
    one with the residual acceleration fitted on both when ``alone`` (no other burn between them) and they are
    at least :data:`MIN_FIT_GAP_S` apart; else under gravity alone."""
    tau1, tau2 = (tb - t_ns[k - 1]) / 1e9, (t_ns[k] - tb) / 1e9
    fit = alone and tau1 + tau2 >= MIN_FIT_GAP_S
    accel = residual_acceleration_rtn(state[k - 1], state[k], tau1, tau2, dv, propagate) if fit else np.zeros(3)
    if tau1 <= tau2:
        pre = propagate(state[k - 1], tau1, accel_rtn_mps2=accel)
        post = pre.copy()
        post[3:] += _dv_eci(pre, dv)
    else:
        post = propagate(state[k], -tau2, accel_rtn_mps2=accel)
        pre = post.copy()
        pre[3:] -= _dv_eci(post, dv)
    return pre, post


def arc_nodes(t_ns: np.ndarray, state: np.ndarray, burns: list[tuple[int, np.ndarray]],
              propagate=propagate_gravity) -> list[tuple]:
    """Coast arcs of one satellite: ``[(t_ns (k,), state (k, 6)), ...]`` covering ``t_ns[0]..t_ns[-1]``.

    ``t_ns`` (n,) increasing sample times, ``state`` (n, 6) (the sample at a burn epoch is post-burn);
    ``burns`` [(t_ns, dv_rtn (3,) m/s)] executed impulses in time order; ``propagate(state, dt_s,
    accel_rtn_mps2)`` as :func:`propagate_gravity`. Burns outside the sampled span are ignored. Each arc ends at
    a burn epoch with the pre-burn state and the next starts there with the post-burn state: the sample at the
    burn when there is one, else the state propagated from the nearer of the two neighbouring samples under
    gravity and the residual acceleration that joins both samples through the burn
    (:func:`residual_acceleration_rtn`: the run's drag, measured on its own states); the other side is that
    state with the executed dv removed or added (same position, velocity jump = dv in the pre-burn RTN frame),
    so both sides agree exactly.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    cuts = [(int(tb), np.asarray(dv, dtype=float)) for tb, dv in burns if t_ns[0] < tb <= t_ns[-1]]
    times = np.array([tb for tb, _ in burns], dtype=np.int64)
    at_burn = {}  # burn time -> (pre, post)
    for tb, dv in cuts:
        k = int(np.searchsorted(t_ns, tb))
        if t_ns[k] == tb:
            post = state[k]
            pre = post.copy()
            pre[3:] -= _dv_eci(post, dv)
        else:
            alone = int(((times > t_ns[k - 1]) & (times <= t_ns[k])).sum()) == 1
            pre, post = _burn_states(t_ns, state, k, tb, dv, alone, propagate)
        at_burn[tb] = (pre, post)
    edges = [int(t_ns[0])] + [tb for tb, _ in cuts] + [int(t_ns[-1]) + 1]
    arcs = []
    for k in range(len(edges) - 1):
        a, b = edges[k], edges[k + 1]
        rows = (t_ns > a) & (t_ns < b) if k else (t_ns >= a) & (t_ns < b)
        tt, xx = list(t_ns[rows]), list(state[rows])
        if k:
            tt.insert(0, a)
            xx.insert(0, at_burn[a][1])
        if k < len(cuts):
            tt.append(b)
            xx.append(at_burn[b][0])
        arcs.append((np.array(tt, dtype=np.int64), np.array(xx, dtype=float)))
    return arcs


def burn_impulses(manoeuvres) -> dict:
    """Executed impulsive manoeuvres per satellite, ``{sat_id: [(t_ns, dv_rtn (3,) m/s), ...]}`` in time order."""
    if not len(manoeuvres):
        return {}
    m = manoeuvres[manoeuvres["status"] == "executed"]
    impulse = (m["type"] == "impulse") if "type" in m.columns else (m["duration_s"] == 0)
    m = m[impulse].sort_values("t_ns", kind="stable")
    cols = ["dv_r_mps", "dv_t_mps", "dv_n_mps"]
    out = {}
    for sid, g in m.groupby("sat_id", sort=False):
        dv = g[cols].to_numpy(float) if all(c in g.columns for c in cols) else np.zeros((len(g), 3))
        out[sid] = list(zip(g["t_ns"].to_numpy(np.int64).tolist(), dv, strict=True))
    return out


def thin_arc(t: np.ndarray, x: np.ndarray, step_ns: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Keep an arc's ends and its samples at multiples of ``step_ns`` after the epoch, none within half a step
    of an end (None: all)."""
    if step_ns is None or t.size <= 2:
        return t, x
    keep = (t % step_ns == 0) & (t - t[0] >= step_ns // 2) & (t[-1] - t >= step_ns // 2)
    keep[[0, -1]] = True  # no node closer than half a step to an end: spacings stay within 0.5..1.5 steps
    if keep.sum() < MAX_NODES:  # a short arc keeps all its samples: enough nodes for the interpolation
        return t, x
    return t[keep], x[keep]


def _densify(t: np.ndarray, x: np.ndarray, pieces: int, propagate) -> tuple[np.ndarray, np.ndarray]:
    """A two-node arc split into ``pieces`` equal intervals with propagated states (from the first node)."""
    tt = np.linspace(t[0], t[-1], pieces + 1).round().astype(np.int64)
    xx = [x[0]] + [propagate(x[0], (ti - t[0]) / 1e9) for ti in tt[1:-1]] + [x[-1]]
    return tt, np.array(xx)


def accurate_arc(sat_id: str, t: np.ndarray, x: np.ndarray, tolerance_m: float, propagate=propagate_gravity,
                 memo: dict | None = None) -> tuple[np.ndarray, np.ndarray, int, float]:
    """``(t_ns, state, nodes, error_m)`` of one arc meeting ``tolerance_m``; KeepsimError when the run's sample
    step is too coarse (the message gives the step that would do). ``memo`` (one dict per satellite) keeps
    the node choice per node spacing (to 1 ms) and node count: the arcs of one satellite share the orbit."""
    memo = {} if memo is None else memo
    budget_m = tolerance_m / ESTIMATE_MARGIN

    def choose(state, step_s, available):
        key = (round(step_s, 3), min(available, MAX_NODES))
        if key not in memo:
            memo[key] = choose_nodes(state, step_s, budget_m, available)
        return memo[key]

    if t.size == 1:  # a lone sample (the run's last, after a burn): a short propagated arc of 2 nodes
        t = np.array([t[0], t[0] + 10**9], dtype=np.int64)
        x = np.array([x[0], propagate(x[0], 1.0)])
    step_s = float(np.max(np.diff(t))) / 1e9
    nodes, err = choose(x[0], step_s, t.size)
    if nodes is None and t.size == 2:  # a short arc between close burns: fill in propagated nodes
        for pieces in range(2, 4 * MAX_NODES + 1):
            tt, xx = _densify(t, x, pieces, propagate)
            nodes, err = choose(xx[0], float(np.max(np.diff(tt))) / 1e9, tt.size)
            if nodes is not None:
                t, x, step_s = tt, xx, float(np.max(np.diff(tt))) / 1e9
                break
    if nodes is None:
        ok = max_step_s(x[0], budget_m, min(MAX_NODES, t.size))
        raise KeepsimError(f"--oem: satellite {sat_id}: states {step_s:g} s apart interpolate to {err:.3g} m "
                           f"at best (Hermite, up to {min(MAX_NODES, t.size)} nodes), above the tolerance of "
                           f"{tolerance_m:g} m / {ESTIMATE_MARGIN:g} (margin); "
                           f"re-run with [output] sample_step_s <= {math.floor(ok):g} s, or export with "
                           f"--interp-tolerance-m {err * ESTIMATE_MARGIN * 1.01:.3g}")
    return t, x, nodes, err
