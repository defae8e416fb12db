"""Tests of policies.qp: the OSQP helper and the L1 impulsive planner.

The L1 optimum is checked against an independent LP solver (scipy HiGHS); failures must come back as
statuses, misuse as ValueError; a realistic drag keeping problem built with sim.kernels.linear must give a plan
that keeps the linear prediction in its box.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from policies.qp import L1ImpulsePlanner, QPProblem, QPSettings, candidate_slots
from sim.core.constants import EARTH_MU_M3PS2, EARTH_RE_M
from sim.kernels import linear as L
from tests.tolerances import ONE_MM
from tests.tolerances import ONE_UM_PER_S as ONE_UMPS

MU = EARTH_MU_M3PS2
R0 = EARTH_RE_M + 500e3
LAM = np.sqrt(MU / R0) / R0
PERIOD = 2 * np.pi / LAM
#: Relative agreement of the OSQP L1 plan with the HiGHS optimum (the regulariser costs <= 0.6 %).
L1_REL_TOL = 1e-2


def lp_optimum(g, free, lower, upper, dv_max, allowed=None):
    """min sum |dv| by HiGHS on the same constraints (no regulariser), with uncontrollable rows dropped."""
    m, n_out, k, c = g.shape
    gf = g.reshape(m * n_out, k * c)
    keep = np.any(gf != 0, axis=1)
    lo = np.broadcast_to(lower, (m, n_out)).ravel()[keep] - free.ravel()[keep]
    hi = np.broadcast_to(upper, (m, n_out)).ravel()[keep] - free.ravel()[keep]
    a = np.hstack([gf[keep], -gf[keep]])
    a_ub, b_ub = np.vstack([a, -a]), np.r_[hi, -lo]
    fin = np.isfinite(b_ub)
    ub = np.broadcast_to(dv_max, (k, c)).copy()
    if allowed is not None:
        ub[~np.asarray(allowed)] = 0.0
    bounds = [(0.0, b) for b in np.tile(ub.ravel(), 2)]
    res = linprog(np.ones(2 * k * c), A_ub=a_ub[fin], b_ub=b_ub[fin], bounds=bounds, method="highs")
    return res


def random_feasible_problem(seed, m=8, n_out=2, k=5, c=2):
    """Random response and a box that a known plan satisfies (so the LP is feasible)."""
    rng = np.random.default_rng(seed)
    g = rng.normal(size=(m, n_out, k, c)) * rng.uniform(10, 1000, size=(1, n_out, 1, 1))
    dv_feasible = rng.uniform(-0.05, 0.05, size=(k, c))
    free = rng.normal(size=(m, n_out)) * 200.0
    y = free + np.einsum("mokc,kc->mo", g, dv_feasible)
    lower = y - rng.uniform(1.0, 50.0, size=y.shape)
    upper = y + rng.uniform(1.0, 50.0, size=y.shape)
    return g, free, lower, upper, 0.1


# --- QPProblem ----------------------------------------------------------------------------------------

def test_qp_problem_solves_a_known_qp():
    """min |x - c|^2 / 2 over a box is the clipped c."""
    c = np.array([2.0, -3.0, 0.5])
    qp = QPProblem(sp.eye(3, format="csc"), -c, sp.eye(3, format="csc"), -np.ones(3), np.ones(3))
    res = qp.solve()
    assert res.ok and res.status == "solved" and res.polished
    np.testing.assert_allclose(res.x, np.clip(c, -1, 1), atol=1e-9)


def test_qp_problem_checks_names_lengths_and_values():
    qp = QPProblem(sp.eye(2, format="csc"), np.zeros(2), sp.eye(2, format="csc"), -np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="q: expected length 2"):
        qp.update_vectors(q=np.zeros(3))
    with pytest.raises(ValueError, match="l: expected length 2"):
        qp.update_vectors(l=np.zeros(1))
    with pytest.raises(ValueError, match="unknown names"):
        qp.update(qq=np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        qp.update_vectors(u=np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match="non-finite"):
        qp.update_vectors(q=np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match="l <= u"):
        qp.update_vectors(l=np.array([2.0, 0.0]))
    with pytest.raises(ValueError, match="Ax: expected length 2"):
        qp.update_matrices(Ax=np.ones(5))
    with pytest.raises(ValueError, match="P"):
        QPProblem(np.eye(2), np.zeros(2), sp.eye(2), -np.ones(2), np.ones(2))
    # infinite bounds are fine
    qp.update_vectors(l=np.array([-np.inf, 0.0]), u=np.array([np.inf, 1.0]))
    assert qp.solve().ok


def test_qp_problem_matrix_update_keeps_pattern():
    a0 = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
    qp = QPProblem(sp.eye(2, format="csc"), np.array([1.0, 1.0]), a0, np.array([1.0, 0, 0]),
                   np.array([1.0, 0.7, 0.7]))
    a1 = sp.csc_matrix(np.array([[1.0, 2.0], [1.0, 0.0], [0.0, 1.0]]))
    qp.update_matrices(Ax=qp.pattern_values(a1, "A"))
    fresh = QPProblem(sp.eye(2, format="csc"), np.array([1.0, 1.0]), a1, np.array([1.0, 0, 0]),
                      np.array([1.0, 0.7, 0.7]))
    np.testing.assert_allclose(qp.solve().x, fresh.solve().x, atol=1e-8)
    with pytest.raises(ValueError, match="outside the fixed sparsity"):
        qp.pattern_values(sp.csc_matrix(np.ones((3, 2))), "A")


def test_qp_problem_iteration_limit_is_a_status():
    qp = QPProblem(sp.eye(2, format="csc"), np.array([1.0, -1.0]),
                   sp.csc_matrix(np.array([[1.0, 1.0]])), np.array([1.0]), np.array([1.0]),
                   QPSettings(max_iter=1, check_termination=1, polishing=False))
    res = qp.solve()
    assert not res.ok and res.status == "max_iter"
    assert np.all(np.isnan(res.x)) and "OSQP_MAX_ITER_REACHED" in res.message


# --- L1 planner ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_l1_plan_matches_linprog(seed):
    g, free, lower, upper, dv_max = random_feasible_problem(seed)
    plan = L1ImpulsePlanner(g).solve(free, lower, upper, dv_max)
    lp = lp_optimum(g, free, lower, upper, dv_max)
    assert lp.status == 0 and plan.ok, plan.message
    assert plan.total_dv_mps == pytest.approx(lp.fun, rel=L1_REL_TOL, abs=ONE_UMPS)
    assert plan.max_violation <= 1e-6 * np.abs(g).max()
    assert np.all(np.abs(plan.dv_mps) <= dv_max + 1e-9)


def test_l1_plan_matches_linprog_with_disallowed_slots():
    g, free, lower, upper, dv_max = random_feasible_problem(11, k=6)
    allowed = np.array([True, False, True, True, False, True])
    plan = L1ImpulsePlanner(g).solve(free, lower - 100.0, upper + 100.0, dv_max, allowed=allowed)
    lp = lp_optimum(g, free, lower - 100.0, upper + 100.0, dv_max, allowed=allowed)
    assert lp.status == 0 and plan.ok
    np.testing.assert_array_equal(plan.dv_mps[~allowed], 0.0)
    assert plan.total_dv_mps == pytest.approx(lp.fun, rel=L1_REL_TOL, abs=ONE_UMPS)


def test_planner_is_reproducible_and_warm_start_helps():
    g, free, lower, upper, dv_max = random_feasible_problem(3)
    first = L1ImpulsePlanner(g)
    a = first.solve(free, lower, upper, dv_max)
    b = L1ImpulsePlanner(g).solve(free, lower, upper, dv_max)
    assert a.qp.iterations == b.qp.iterations
    np.testing.assert_array_equal(a.dv_mps, b.dv_mps)
    shifted = free + 0.5  # a receding-horizon-like small change
    warm = first.solve(shifted, lower, upper, dv_max)
    cold = L1ImpulsePlanner(g).solve(shifted, lower, upper, dv_max)
    assert warm.ok and cold.ok
    assert warm.qp.iterations < cold.qp.iterations
    np.testing.assert_allclose(warm.dv_mps, cold.dv_mps, atol=1e-6)


def test_infeasible_box_is_a_status_and_planner_recovers():
    g, free, lower, upper, dv_max = random_feasible_problem(5)
    planner = L1ImpulsePlanner(g)
    bad = planner.solve(free, lower, upper, 1e-5)  # far too little delta-v to reach the box
    assert not bad.ok and bad.status == "infeasible", bad.message
    assert np.all(np.isnan(bad.dv_mps)) and np.all(np.isnan(bad.predicted))
    good = planner.solve(free, lower, upper, dv_max)
    assert good.ok


def test_planner_input_errors():
    g, free, lower, upper, dv_max = random_feasible_problem(0)
    planner = L1ImpulsePlanner(g)
    with pytest.raises(ValueError, match="free_drift"):
        planner.solve(free[:-1], lower, upper, dv_max)
    with pytest.raises(ValueError, match="allowed"):
        planner.solve(free, lower, upper, dv_max, allowed=np.ones(3, dtype=bool))
    with pytest.raises(ValueError, match="dv_max_mps"):
        planner.solve(free, lower, upper, -1.0)
    with pytest.raises(ValueError, match="lower <= upper"):
        planner.solve(free, upper, lower, dv_max)
    with pytest.raises(ValueError, match="response"):
        L1ImpulsePlanner(g[0])
    with pytest.raises(ValueError, match="weights"):
        L1ImpulsePlanner(g, weights=[1.0, -1.0])


def test_slot_l1_bound_and_component_weights():
    g, free, lower, upper, _ = random_feasible_problem(7)
    plan = L1ImpulsePlanner(g, slot_l1_max_mps=0.06).solve(free, lower, upper, 0.1)
    assert plan.ok
    assert np.all(np.abs(plan.dv_mps).sum(axis=1) <= 0.06 + 1e-8)
    # a large weight on component 1 makes the planner avoid it where it can
    heavy = L1ImpulsePlanner(g, weights=[1.0, 50.0]).solve(free, lower, upper, 0.1)
    assert heavy.ok and np.abs(heavy.dv_mps[:, 1]).sum() <= np.abs(plan.dv_mps[:, 1]).sum() + 1e-9


def test_candidate_slots():
    t, allowed = candidate_slots(0.0, 1000.0, 250.0, windows_s=[[100.0, 600.0], [900.0, 1200.0]])
    np.testing.assert_allclose(t, [0.0, 250.0, 500.0, 750.0, 1000.0])
    np.testing.assert_array_equal(allowed, [False, True, True, False, True])
    with pytest.raises(ValueError, match="min_spacing_s"):
        candidate_slots(0.0, 10.0, 0.0)


# --- a realistic keeping problem ------------------------------------------------------------------------

def drag_problem(revs=5, box_m=50.0, drag_mps2=-5e-7):
    t_slots, _ = candidate_slots(0.0, revs * PERIOD, PERIOD / 4)
    t_checks = np.linspace(0.0, revs * PERIOD, 20 * revs + 1)
    outputs = ("dr_m", "along_m")
    g = L.impulse_response_matrix(R0, MU, t_slots, t_checks, outputs=outputs)
    drift = L.constant_acceleration_response(R0, MU, np.array([0.0, drag_mps2, 0.0]), t_checks)
    free = np.stack([drift[:, 0], R0 * drift[:, 3]], axis=1)
    lower = np.array([-np.inf, -box_m])
    upper = np.array([np.inf, box_m])
    return t_slots, t_checks, g, free, lower, upper


def test_drag_keeping_plan_stays_in_box():
    t_slots, t_checks, g, free, lower, upper = drag_problem()
    assert free[:, 1].max() > 10 * upper[1]  # without burns the box is left
    plan = L1ImpulsePlanner(g).solve(free, lower, upper, 0.5)
    assert plan.ok, plan.message
    # the prediction, recomputed independently from velocity jumps propagated with eq. 1-9, is in the box
    dev = np.zeros((t_checks.size, 6))
    for t_i, dv in zip(t_slots, plan.dv_mps, strict=True):
        jump = np.array([0.0, dv[0], dv[1], 0.0, 0.0, dv[2]])
        dev += np.where((t_checks >= t_i)[:, None], L.propagate_free(R0, MU, jump, t_checks - t_i), 0.0)
    along = free[:, 1] + R0 * dev[:, 3]
    np.testing.assert_allclose(along, plan.predicted[:, 1], atol=ONE_MM)
    assert np.all(np.abs(along) <= upper[1] + ONE_MM)
    # drag make-up is along-track; the cost is the planner's own L1 total and matches HiGHS
    assert np.abs(plan.dv_mps[:, 1]).sum() >= 0.99 * plan.total_dv_mps
    lp = lp_optimum(g, free, lower, upper, 0.5)
    assert plan.total_dv_mps == pytest.approx(lp.fun, rel=L1_REL_TOL)
    # the position rows at t = 0 cannot be influenced and are left unconstrained (and reported)
    assert "uncontrollable" in plan.message


def test_receding_horizon_updates_only_vectors():
    _, t_checks, g, free, lower, upper = drag_problem(revs=3)
    planner = L1ImpulsePlanner(g)
    first = planner.solve(free, lower, upper, 0.5)
    # one step later the relative grids are the same: same G, new free drift (start offset 20 m)
    later = planner.solve(free + np.array([0.0, 20.0]), lower, upper, 0.5)
    assert first.ok and later.ok
    assert later.total_dv_mps >= first.total_dv_mps - 1e-9
    # a new reference radius keeps the sparsity: values only
    g2 = L.impulse_response_matrix(R0 + 50e3, MU, *_grids(3), outputs=("dr_m", "along_m"))
    planner.update_response(g2)
    fresh = L1ImpulsePlanner(g2).solve(free, lower, upper, 0.5)
    again = planner.solve(free, lower, upper, 0.5)
    assert again.total_dv_mps == pytest.approx(fresh.total_dv_mps, rel=1e-6)
    with pytest.raises(ValueError, match="outside the sparsity"):
        planner.update_response(np.ones_like(g2))


def _grids(revs):
    return candidate_slots(0.0, revs * PERIOD, PERIOD / 4)[0], np.linspace(0.0, revs * PERIOD, 20 * revs + 1)


def test_solve_many_equals_solves_in_turn():
    """A batch is the same as the same problems solved one after the other (statuses, plans)."""
    g, free, lower, upper, dv_max = random_feasible_problem(7)
    rng = np.random.default_rng(7)
    frees = free[None] + rng.normal(size=(4, *free.shape)) * 5.0
    dmax = np.array([dv_max, dv_max, 1e-5, dv_max])  # the third cannot reach its box
    batch = L1ImpulsePlanner(g).solve_many(frees, lower, upper, dmax[:, None, None])
    one = L1ImpulsePlanner(g)
    for plan, f, d in zip(batch, frees, dmax, strict=True):
        alone = one.solve(f, lower, upper, d)
        assert (plan.ok, plan.status) == (alone.ok, alone.status)
        if plan.ok:
            np.testing.assert_allclose(plan.dv_mps, alone.dv_mps, atol=1e-9)
    assert [p.ok for p in batch] == [True, True, False, True]
    with pytest.raises(ValueError, match="free_drift"):
        one.solve_many(free, lower, upper, dv_max)  # (m, n_out): not a batch


def test_single_binding_row_plans_start_at_their_optimum():
    """The usual keeping plan (one box row binds, one impulse) is guessed exactly: OSQP stops at its first
    termination check, and the plan is the LP optimum."""
    from policies.keeping.model import Grid

    grid = Grid(r0_m=R0, mu_m3ps2=MU, i_ref_rad=0.9, period_s=PERIOD, slots_per_orbit=2, window_orbits=1,
                max_orbits=64)
    g = grid.response(("t",), (0,))
    tc = grid.check_times_s
    box = 5000.0
    planner = L1ImpulsePlanner(g, regularisation=1e-3, slot_weights=np.array([1.0, 1.01]))
    for drag in (-2e-7, -5e-7, -1e-6):  # along-track drag accelerations, m/s^2
        free = (0.9 * box - 1.5 * drag * tc**2)[:, None]  # near the front edge, drifting forward
        horizon = np.sqrt(2 * 1.9 * box / (3 * abs(drag))) + np.sqrt(4 * box / (3 * abs(drag)))
        upper = np.where(tc[:, None] <= horizon, box, np.inf)
        plan = planner.solve(free, -upper, upper, 2.0)
        lp = lp_optimum(g, free, -upper, upper, 2.0)
        assert plan.ok and plan.qp.iterations <= QPSettings().check_termination, plan.message
        assert plan.total_dv_mps == pytest.approx(lp.fun, rel=L1_REL_TOL)
        assert np.count_nonzero(np.abs(plan.dv_mps) > 1e-9) == 1
