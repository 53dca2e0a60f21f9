"""
The finder's least-squares solver (``diagnosis.optimize``): converges where it must, keeps to
the unit box, says why it stopped, and spends fewer Jacobians than steps."""

import numpy as np
import pytest

from jaw_sim_pkg.diagnosis.optimize import Status, least_squares_lm, least_squares_lm_many


def _fd(fun, h=1e-7):
    def jac(x):
        r0 = fun(x)
        cols = []
        for i in range(x.size):
            v = x.copy()
            step = h if v[i] + h <= 1.0 else -h
            v[i] += step
            cols.append((fun(v) - r0) / step)
        return np.array(cols).T
    return jac


def _rosenbrock(x):
    # Rosenbrock's valley mapped into the unit box: optimum at (0.6, 0.36) in these coordinates
    a, b = 0.6, 10.0
    return np.array([a - x[0], b * (x[1] - x[0] ** 2)])


def test_converges_to_the_optimum_of_a_curved_valley():
    res = least_squares_lm(_rosenbrock, _fd(_rosenbrock), np.array([0.05, 0.9]), 200)
    assert res.status.converged, res.status
    np.testing.assert_allclose(res.x, [0.6, 0.36], atol=1e-4)
    assert res.cost < 1e-8


def test_an_optimum_outside_the_box_ends_on_its_bound():
    def fun(x):
        return np.array([x[0] - 1.7, 3.0 * (x[1] - 0.25)])    # x0 wants 1.7: held at 1
    res = least_squares_lm(fun, _fd(fun), np.array([0.2, 0.9]), 100)
    assert res.status.converged, res.status
    assert 0.0 <= res.x.min() and res.x.max() <= 1.0
    np.testing.assert_allclose(res.x, [1.0, 0.25], atol=1e-6)


def test_broyden_updates_save_jacobians_on_a_mildly_nonlinear_problem():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(40, 6))
    x_true = rng.uniform(0.2, 0.8, 6)
    y = np.tanh(a @ x_true)

    def fun(x):
        return np.tanh(a @ x) - y
    res = least_squares_lm(fun, _fd(fun), np.full(6, 0.5), 100)
    assert res.status.converged, res.status
    np.testing.assert_allclose(res.x, x_true, atol=1e-4)
    # one Jacobian per step would be nsteps + 1: the updates must save some
    assert res.njev < res.nsteps, (res.njev, res.nsteps)


def test_the_returned_jacobian_is_fresh_at_the_optimum():
    res = least_squares_lm(_rosenbrock, _fd(_rosenbrock), np.array([0.05, 0.9]), 200)
    np.testing.assert_allclose(res.jac, _fd(_rosenbrock)(res.x), atol=1e-5)


def test_a_spent_budget_is_reported_not_called_convergence():
    res = least_squares_lm(_rosenbrock, _fd(_rosenbrock), np.array([0.05, 0.9]), 2)
    assert res.status is Status.MAX_STEPS and not res.status.converged
    assert res.nsteps == 2


def test_a_start_jacobian_is_used_and_a_wrong_one_recovered_from():
    x0 = np.array([0.05, 0.9])
    exact = _fd(_rosenbrock)(x0)
    good = least_squares_lm(_rosenbrock, _fd(_rosenbrock), x0, 200, jac0=exact)
    bad = least_squares_lm(_rosenbrock, _fd(_rosenbrock), x0, 200, jac0=-exact)
    for res in (good, bad):
        assert res.status.converged
        np.testing.assert_allclose(res.x, [0.6, 0.36], atol=1e-4)
    assert good.njev <= bad.njev


@pytest.mark.parametrize('x0', [[0.0, 0.0], [1.0, 1.0]])
def test_a_start_on_the_bounds_moves_inwards(x0):
    res = least_squares_lm(_rosenbrock, _fd(_rosenbrock), np.array(x0), 300)
    np.testing.assert_allclose(res.x, [0.6, 0.36], atol=1e-4)


def test_without_a_final_jacobian_the_last_update_is_returned_and_flagged():
    fun, jac = _rosenbrock, _fd(_rosenbrock)
    counted = {'n': 0}

    def counting_jac(x):
        counted['n'] += 1
        return jac(x)
    res = least_squares_lm(fun, counting_jac, np.array([0.05, 0.9]), 6, final_jacobian=False,
                           jac0=jac(np.array([0.05, 0.9])))
    assert counted['n'] == res.njev
    if not res.jac_fresh:
        # a Broyden update: close to the truth along the path, not equal to it
        assert not np.allclose(res.jac, jac(res.x), atol=1e-9)
    full = least_squares_lm(fun, jac, np.array([0.05, 0.9]), 6, jac0=jac(np.array([0.05, 0.9])))
    assert full.jac_fresh and full.njev >= res.njev


def test_a_refresh_cap_of_zero_computes_no_jacobian_beyond_the_start():
    calls = {'n': 0}

    def jac(x):
        calls['n'] += 1
        return _fd(_rosenbrock)(x)
    x0 = np.array([0.05, 0.9])
    res = least_squares_lm(_rosenbrock, jac, x0, 8, jac0=_fd(_rosenbrock)(x0),
                           final_jacobian=False, max_refresh=0)
    assert calls['n'] == 0 and res.njev == 0
    assert res.cost <= float(_rosenbrock(x0) @ _rosenbrock(x0))


def _rough_problem():
    """
    Return a linear misfit (chi2 ~ 230 at its optimum) with a ripple at the difference step.

    The ripple stands for the model's step-size decisions, which make the finder's residuals
    rough at the scale of its finite-difference step (1e-3): the fresh Jacobians then promise
    gains that no step realizes.
    """
    rng = np.random.default_rng(1)
    a = rng.normal(size=(200, 6))
    y = a @ rng.uniform(0.3, 0.7, 6) + rng.normal(size=200)
    b = rng.normal(size=(200, 6))

    def fun(x):
        return a @ x - y + 1e-3 * np.sin(2.0 * np.pi / 3e-3 * (b @ x))
    smooth = a @ np.linalg.lstsq(a, y, rcond=None)[0] - y
    return fun, _fd(fun, h=1e-3), float(smooth @ smooth)


def test_fresh_jacobians_that_stop_paying_end_the_fit_as_converged():
    fun, jac, smooth_optimum = _rough_problem()
    res = least_squares_lm(fun, jac, np.full(6, 0.5), 60)
    # before the no-gain test this spent the whole budget (MAX_STEPS) on 18 Jacobians, each
    # bought for a step that gained ~1e-6 of the chi-square
    assert res.status is Status.NO_GAIN and res.status.converged, res.status
    assert res.nsteps < 60 and res.njev <= 12, (res.nsteps, res.njev)
    # and it stopped where spending the budget would not have gone: within 1e-3 of the
    # chi-square of the smooth problem's optimum (the ripple costs about 0.1 of 230)
    assert res.cost <= smooth_optimum * (1.0 + 1e-3), (res.cost, smooth_optimum)


def test_a_decreasing_fit_is_not_stopped_for_no_gain():
    # the curved valley gains a lot between its fresh Jacobians until it converges
    res = least_squares_lm(_rosenbrock, _fd(_rosenbrock), np.array([0.05, 0.9]), 200)
    assert res.status is not Status.NO_GAIN


def test_runs_in_lockstep_take_exactly_the_steps_they_take_alone():
    """``least_squares_lm_many``: each run bitwise as alone, their residuals asked together."""
    rng = np.random.default_rng(5)
    a = rng.normal(size=(30, 4))
    y = np.tanh(a @ rng.uniform(0.2, 0.8, 4))

    def fun(x):
        return np.tanh(a @ x) - y
    starts = [(np.full(4, 0.5), 100, {}), (np.array([0.05, 0.9, 0.3, 0.7]), 100, {}),
              (np.array([0.05, 0.9]), 200, {'max_refresh': 0})]     # two problems, one batch
    funs = [fun, fun, _rosenbrock]
    alone = [least_squares_lm(f, _fd(f), x0, n, **kw) for f, (x0, n, kw) in zip(funs, starts)]
    batches = []

    def fun_many(asked):
        batches.append(len(asked))
        return [funs[k](x) for k, x in asked]
    together = least_squares_lm_many(starts, fun_many, lambda k, x: _fd(funs[k])(x))
    for one, other in zip(alone, together):
        assert np.array_equal(one.x, other.x) and one.cost == other.cost
        assert (one.nsteps, one.njev, one.nfev, one.status) == \
            (other.nsteps, other.njev, other.nfev, other.status)
    # the residuals of the runs still going were asked in one call per round
    assert max(batches) == 3 and sum(batches) == sum(r.nsteps + 1 for r in alone)
