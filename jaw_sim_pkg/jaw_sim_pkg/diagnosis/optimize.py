"""
A bounded Levenberg-Marquardt least-squares solver that spends model runs where they pay.

The finder's residuals cost one batch of model runs per point, and a finite-difference
Jacobian costs one run per free parameter (two dozen).  scipy's ``trf`` recomputes the
Jacobian at every accepted step, so a 12-step budget buys about 300 runs and still stops
short of the optimum (a reflex depth 0.49 at 12 steps, 0.55 at 60, for a truth of 0.60).
Here the Jacobian is updated between its finite-difference refreshes by Broyden's rank-one
formula (More, Garbow and Hillstrom's MINPACK practice), and refreshed only when a step
fails on an updated one: a converged fit then costs a few Jacobians instead of one per step.

The box is [0, 1] in every coordinate (the fit's mapping, ``refit.FreeParameter``).  A
coordinate at a bound whose gradient pushes outwards is held for the step (an active set),
and every step is clipped onto the box.  The damping is Marquardt's (scaled by the diagonal
of J^T J), raised on a failed step and lowered on a good one (Nielsen's rule).

Convergence: on a fresh Jacobian, the chi-square decrease the linear model promises for an
undamped (Gauss-Newton) step is below ``ftol`` of the chi-square, or the gradient's scaled
norm is below ``gtol`` (first-order optimality), or the step is below ``xtol``; or the
decrease actually reached between fresh Jacobians stays below ``ftol`` of the chi-square
``NO_GAIN_JACOBIANS`` times running (MINPACK's actual-reduction test, per Jacobian: a residual
rough at the scale of the finite-difference step promises gains that no step realizes).  A fit
that runs out of steps says so (``status``).

The solver is a generator (``lm_run``) that asks for residuals and Jacobians: one run is
driven by ``least_squares_lm``, several in lockstep by ``least_squares_lm_many``, which
evaluates the residuals they ask for in a round together (one batch of the model).
"""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

# Steps per fit, the default of every fit (``refit.fit``) and of ``diagnose --budget``: each
# step is one model evaluation, the Jacobian is Broyden-updated between its batched
# finite-difference refreshes, and a fit stops at convergence (``Status``) or after this many
DEFAULT_BUDGET = 40


class Status(enum.Enum):
    """Why the solver stopped."""

    FTOL = 'relative chi-square decrease below ftol'
    GTOL = 'scaled gradient below gtol'
    XTOL = 'step below xtol'
    NO_GAIN = 'actual chi-square decrease below ftol between fresh Jacobians'
    MAX_STEPS = 'step budget spent'
    STALLED = 'no decrease even at the largest damping'

    @property
    def converged(self) -> bool:
        """Tell whether the stop is a convergence criterion (not a budget or a stall)."""
        return self in (Status.FTOL, Status.GTOL, Status.XTOL, Status.NO_GAIN)


@dataclasses.dataclass
class Result:
    """The solver's answer: the optimum, its residuals and a fresh Jacobian there."""

    x: np.ndarray
    fun: np.ndarray
    jac: np.ndarray          # finite differences at x (unless ``jac_fresh`` is False)
    cost: float              # sum of squares of ``fun``
    nfev: int                # residual evaluations (points), Jacobians' columns included
    njev: int                # finite-difference Jacobians
    nsteps: int
    status: Status
    jac_fresh: bool = True   # False: ``jac`` is a Broyden update (``final_jacobian=False``)


FTOL = 1e-5
GTOL = 1e-6
XTOL = 1e-7
LAMBDA_MAX = 1e8
RADIUS_MAX = 1.0       # the trust radius (max-norm of a step, unit-box coordinates)
RADIUS_MIN = 1e-6
# fresh Jacobians in a row after each of which less than ftol of the chi-square was gained:
# converged as far as the finite differences can tell.  Measured on the 48-condition
# diagnosis (2026-12-21): refits whose chi-square moved by less than 0.1 in 2 600 over 12 to
# 17 fresh Jacobians, each spending a Jacobian on one step gaining ~1e-6 of it
NO_GAIN_JACOBIANS = 2


def _free_mask(x, g):
    """Coordinates free for the next step: not pressed against a bound by the gradient."""
    at_lo = (x <= 0.0) & (g > 0.0)
    at_hi = (x >= 1.0) & (g < 0.0)
    return ~(at_lo | at_hi)


@dataclasses.dataclass
class _State:
    """The solver between steps: the point, its residuals, the Jacobian and the damping."""

    x: np.ndarray
    r: np.ndarray
    cost: float
    J: np.ndarray | None = None
    fresh: bool = False        # J is a finite-difference Jacobian at x (not a Broyden update)
    nfev: int = 1
    njev: int = 0
    lam: float = 1e-3          # Marquardt damping
    nu: float = 2.0            # its growth factor on a failed step (Nielsen)
    radius: float = 0.2        # trust radius, max-norm in the unit box
    d_seen: np.ndarray | None = None   # the largest diagonal of J^T J seen, per coordinate
    refreshed: int = 0         # finite-difference Jacobians after the first
    cycle_cost: float | None = None    # the chi-square at the last fresh Jacobian
    quiet: int = 0             # fresh Jacobians in a row gaining < ftol (``NO_GAIN_JACOBIANS``)

    def refresh(self, jac_at_x, in_loop: bool = False) -> None:
        """Take the finite-difference Jacobian at ``x`` (``in_loop``: counted in ``refreshed``)."""
        self.J, self.fresh = jac_at_x, True
        self.nfev, self.njev = self.nfev + self.x.size, self.njev + 1
        self.refreshed += int(in_loop)
        self.cycle_cost = self.cost

    def no_gain(self, ftol: float) -> bool:
        """
        Before a refresh within the loop: tell whether the fresh Jacobians stopped paying.

        True when the steps since the last fresh Jacobian gained less than ``ftol`` of the
        chi-square, ``NO_GAIN_JACOBIANS`` times running (the count of such Jacobians is kept).
        """
        if self.cycle_cost is not None:
            gained = self.cycle_cost - self.cost >= ftol * self.cost
            self.quiet = 0 if gained else self.quiet + 1
        return self.quiet >= NO_GAIN_JACOBIANS


def least_squares_lm(fun, jac, x0, max_steps: int, **options) -> Result:
    """
    Minimize ``sum(fun(x)**2)`` over the unit box from ``x0``.

    ``fun(x)`` returns the residual vector; ``jac(x)`` its finite-difference Jacobian
    (rows x len(x)).  ``max_steps`` bounds the trial steps (each one residual evaluation).
    The options (``lm_run``): ``jac0``, an approximation at ``x0`` to start from (a fit
    extending another one's optimum reuses its Jacobian), refreshed when it first fails;
    without ``final_jacobian`` the returned Jacobian may be the last Broyden update
    (``jac_fresh`` says which): a short fit that only starts another one needs no fresh one;
    ``max_refresh`` caps the finite-difference Jacobians after the first (None: as many as
    steps fail on an updated one), at the cap a failed step only raises the damping;
    ``ftol``, ``gtol``, ``xtol``, ``lam0``, ``radius0``.
    """
    run = lm_run(x0, max_steps, **options)
    request = next(run)
    try:
        while True:
            kind, x = request
            request = run.send(fun(x) if kind == 'fun' else jac(x))
    except StopIteration as done:
        return done.value


def least_squares_lm_many(starts, fun_many, jac) -> list[Result]:
    """
    Run several ``least_squares_lm`` minimizations in lockstep; their results, in order.

    ``starts``: (x0, max_steps, options) per run.  Each round, the residuals every unfinished
    run asks for are evaluated together, ``fun_many([(k, x), ...])`` returning their residual
    vectors in order (one batch of the model for all of them); ``jac(k, x)`` gives run k's
    Jacobian.  Each run takes exactly the steps it takes alone, so a run's result is
    bitwise ``least_squares_lm``'s whenever ``fun_many`` gives what ``fun`` would.
    """
    runs = [lm_run(x0, n, **options) for x0, n, options in starts]
    requests = {k: next(run) for k, run in enumerate(runs)}
    results = [None] * len(runs)
    while requests:
        asked = [(k, x) for k, (kind, x) in requests.items() if kind == 'fun']
        answers = dict(zip([k for k, _ in asked], fun_many(asked) if asked else []))
        for k, (kind, x) in requests.items():
            if kind == 'jac':
                answers[k] = jac(k, x)
        for k, answer in answers.items():
            try:
                requests[k] = runs[k].send(answer)
            except StopIteration as done:
                results[k] = done.value
                del requests[k]
    return results


def lm_run(x0, max_steps: int, *, jac0=None, ftol=FTOL, gtol=GTOL, xtol=XTOL, lam0=1e-3,
           radius0=0.2, final_jacobian=True, max_refresh=None):
    """
    Run the solver of ``least_squares_lm`` as a generator: it yields what it needs.

    ``('fun', x)`` asks for the residual vector at x, ``('jac', x)`` for the
    finite-difference Jacobian there; the generator returns the ``Result``.
    """
    x = np.clip(np.asarray(x0, dtype=np.float64), 0.0, 1.0)
    r = yield ('fun', x)
    s = _State(x, r, float(r @ r), lam=lam0, radius=radius0)
    if jac0 is not None and jac0.shape == (r.size, x.size) and np.all(np.isfinite(jac0)):
        s.J = np.array(jac0, dtype=np.float64)
    else:
        s.refresh((yield ('jac', s.x)))
    may_refresh = (lambda: max_refresh is None or s.refreshed < max_refresh)
    status = Status.MAX_STEPS
    steps = 0
    while steps < max_steps:
        g, free, jtj, d = _scaled_gradient(s)
        stop = _converged(s, g, free, d, ftol, gtol)
        if stop is not None:
            status = stop
            break
        x_new = _damped_step(s, g, free, jtj, d)
        step = x_new - s.x
        if float(np.linalg.norm(step)) <= xtol * (xtol + float(np.linalg.norm(s.x))):
            if s.fresh or not may_refresh():
                status = Status.XTOL
                break
            if s.no_gain(ftol):
                status = Status.NO_GAIN
                break
            s.refresh((yield ('jac', s.x)), in_loop=True)
            continue
        r_new = yield ('fun', x_new)
        s.nfev += 1
        steps += 1
        cost_new = float(r_new @ r_new)
        if np.isfinite(cost_new) and cost_new < s.cost:
            _accept(s, x_new, r_new, cost_new, step)
        elif not s.fresh and may_refresh():
            # an updated Jacobian misled the step: refresh it before damping harder, unless
            # the fresh ones stopped paying
            if s.no_gain(ftol):
                status = Status.NO_GAIN
                break
            s.refresh((yield ('jac', s.x)), in_loop=True)
        elif _reject(s, step):
            status = Status.STALLED
            break
    if not s.fresh and final_jacobian:
        s.refresh((yield ('jac', s.x)))
    return Result(s.x, s.r, s.J, s.cost, s.nfev, s.njev, steps, status,
                  s.fresh or final_jacobian)


def _scaled_gradient(s: _State):
    """Return the gradient, the free coordinates, J^T J and Marquardt's diagonal scaling."""
    g = s.J.T @ s.r
    free = _free_mask(s.x, g)
    jtj = s.J.T @ s.J
    # Marquardt's scaling by the largest diagonal seen (More 1978): a direction that was once
    # stiff stays damped as such when the valley turns
    s.d_seen = np.maximum(s.d_seen, np.diag(jtj)) if s.d_seen is not None else \
        np.diag(jtj).copy()
    d = s.d_seen.copy()
    d[d <= 0.0] = max(float(d.max(initial=0.0)), 1.0) * 1e-12
    return g, free, jtj, d


def _converged(s: _State, g, free, d, ftol: float, gtol: float) -> Status | None:
    """Return the convergence criterion met at ``s.x`` (on a fresh Jacobian), or None."""
    sg = np.abs(g) / np.sqrt(d * max(s.cost, 1e-300))
    if s.fresh and float(np.max(sg[free], initial=0.0)) < gtol:
        return Status.GTOL
    if not free.any():
        return Status.GTOL
    if s.fresh:
        # what the linear model could still gain with an undamped step: nothing worth a step
        # is convergence (a damped step's small decrease is not: the damping made it)
        jf = s.J[:, free]
        gn = np.linalg.lstsq(jf, -s.r, rcond=None)[0]
        gain = s.cost - float(np.sum((s.r + jf @ gn) ** 2))
        if gain < ftol * s.cost:
            return Status.FTOL
    return None


def _damped_step(s: _State, g, free, jtj, d) -> np.ndarray:
    """Return the point of the damped step on the free coordinates, in the trust radius."""
    a = jtj[np.ix_(free, free)] + s.lam * np.diag(d[free])
    try:
        step_f = -np.linalg.solve(a, g[free])
    except np.linalg.LinAlgError:
        step_f = -np.linalg.lstsq(a, g[free], rcond=None)[0]
    step = np.zeros_like(s.x)
    step[free] = step_f
    # a trust radius in the unit box caps the damped step: far from the optimum (an impact
    # spike misaligned in time) a Gauss-Newton step can leave the region the model can
    # integrate at all, and such failed steps would spend the budget
    longest = float(np.max(np.abs(step)))
    if longest > s.radius:
        step *= s.radius / longest
    return np.clip(s.x + step, 0.0, 1.0)


def _accept(s: _State, x_new, r_new, cost_new: float, step) -> None:
    """Move to a step that lowered the chi-square; update the Jacobian, damping and radius."""
    predicted = s.cost - float(np.sum((s.r + s.J @ step) ** 2))
    # Broyden's rank-one update along the accepted step (a rejected one on a fresh Jacobian
    # only raises the damping; on an updated one the Jacobian is refreshed)
    s.J = s.J + np.outer(r_new - s.r - s.J @ step, step) / float(step @ step)
    s.fresh = False
    rho = (s.cost - cost_new) / predicted if predicted > 0 else 0.0
    s.lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
    s.nu = 2.0
    if rho > 0.75:
        s.radius = min(RADIUS_MAX, max(s.radius, 3.0 * float(np.max(np.abs(step)))))
    elif rho < 0.25:
        s.radius = max(RADIUS_MIN, 0.5 * s.radius)
    s.x, s.r, s.cost = x_new, r_new, cost_new


def _reject(s: _State, step) -> bool:
    """Raise the damping after a failed step; True when it passes ``LAMBDA_MAX`` (stalled)."""
    s.lam *= s.nu
    s.nu *= 2.0
    s.radius = max(RADIUS_MIN, 0.25 * float(np.max(np.abs(step))))
    return s.lam > LAMBDA_MAX
