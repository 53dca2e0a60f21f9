"""
Baseline (b): OpenSim 4.6 forward simulation of an equivalent one-degree-of-freedom jaw.

The model (built per condition from the registry and ``model.equilibrium.static_state``):

* one body, the mandible, of the model's effective mass (0.230 kg), on a slider joint along
  the line of action (x, closing positive), no gravity (our model has none);
* two ``Millard2012EquilibriumMuscle`` actuators along that line, with the registry's
  maximal forces, optimal fibre lengths and tendon slack lengths, pennation 0: the closers
  (622 N, 75.6 mm) from a ground point above the jaw, the openers (288 N, 45.1 mm) from a
  point below, at the muscle-tendon lengths of our static bite, so that closing shortens the
  closers and lengthens the openers 1:1 as in our model;
* Millard's tendon strain at Fmax set to the registry's, and its maximal contraction
  velocity to our model's Vmax at the static recruitment (in optimal lengths per second);
* constant excitations, equal to the activations whose muscle-tendon equilibrium gives our
  static forces (closers Fstart + Fopeners, openers Fopeners), found by bisection;
* the static bite: a prescribed force on the mandible that balances the muscles (-Fstart;
  more where Millard's passive force alone exceeds our static closer force, so that the
  closers sit at Millard's minimum activation 0.01) until the release, then none: the free
  jaw (our ``Condition(free_jaw=True)``).

What differs from our model (so results agree only roughly): Millard's curves (active and
passive force-length, force-velocity with its eccentric branch, tendon force-strain), not
Otten's, ours' exponential sheet or our eccentric asymptote; Millard's equilibrium muscle
has no internal mass (ours has 20 g and 5 g moving between fibres and sheet) and carries a
fibre damping of 0.1 Fmax per Vmax; no tendinous-sheet damping (ours 5 N s/m); no tooth
suspension (our bite force sits in a 0.8 MN/m spring; here it is an external force that
vanishes at the release); activation dynamics present but at equilibrium (constant).
Integration: OpenSim's default Manager (Runge-Kutta-Merson, error controlled, accuracy
``ACCURACY``).
"""

from __future__ import annotations

import math
import os

import numpy as np

# ``import opensim`` rewrites PATH and LD_LIBRARY_PATH of this process's environment, which
# child processes inherit (rclpy's C extension then no longer loads in a `rig` started from
# here); the libraries this process loaded stay loaded, so the old values go back
_SAVED_ENV = {k: os.environ.get(k) for k in ('PATH', 'LD_LIBRARY_PATH')}
import opensim as osim  # noqa: E402
for _k, _v in _SAVED_ENV.items():
    if _v is None:
        os.environ.pop(_k, None)
    else:
        os.environ[_k] = _v

from jaw_sim_pkg.model import layout as L  # noqa: E402
from jaw_sim_pkg.model.equilibrium import static_state  # noqa: E402
from jaw_sim_pkg.model.parameters import INDEX  # noqa: E402

ACCURACY = 1e-5          # OpenSim's default integrator accuracy
DEFAULT_FIBER_DAMPING = 0.1   # Millard2012EquilibriumMuscle's default

osim.Logger.removeFileSink()          # no opensim.log in the working directory
osim.Logger.setLevelString('error')   # no per-integration report on stdout
Q_PATH = '/jointset/slider/q/value'
U_PATH = '/jointset/slider/q/speed'


class JawModel:
    """The OpenSim model of one condition, ready to simulate from its static bite."""

    def __init__(self, params, cond, static_s=0.005, fiber_damping=DEFAULT_FIBER_DAMPING,
                 match_force_velocity=True):
        p = np.asarray(params, dtype=np.float64)
        y0, aux = static_state(p, cond)
        self.cond = cond
        self.static_s = static_s
        self.fstart_n = cond.fstart_n
        self.target_n = {'closer': cond.fstart_n + aux[L.OPENER_FORCE],
                         'opener': aux[L.OPENER_FORCE]}
        m = osim.Model()
        m.setName('jaw_1dof')
        m.setGravity(osim.Vec3(0.0, 0.0, 0.0))
        body = osim.Body('mandible', float(p[INDEX['mandible_mass']]), osim.Vec3(0.0),
                         osim.Inertia(1e-4, 1e-4, 1e-4))
        m.addBody(body)
        joint = osim.SliderJoint('slider', m.getGround(), osim.Vec3(0.0), osim.Vec3(0.0),
                                 body, osim.Vec3(0.0), osim.Vec3(0.0))
        q = joint.updCoordinate()
        q.setName('q')
        q.setRangeMin(-0.1)
        q.setRangeMax(0.1)
        q.setDefaultValue(0.0)
        q.setDefaultSpeedValue(0.0)
        m.addJoint(joint)
        self.muscles = {}
        for muscle, sign, i_mtu, i_vmax, i_k in (
                ('closer', 1.0, L.CLOSER_MTU_STATIC, L.CLOSER_VMAX, L.CLOSER_K),
                ('opener', -1.0, L.OPENER_MTU_STATIC, L.OPENER_VMAX, L.OPENER_K)):
            lopt = float(p[INDEX[f'{muscle}_optimal_fibre_length']])
            mus = osim.Millard2012EquilibriumMuscle(
                muscle, float(p[INDEX[f'{muscle}_fmax']]), lopt,
                float(p[INDEX[f'{muscle}_tendon_rest_length']]), 0.0)
            mus.set_max_contraction_velocity(float(aux[i_vmax]) / lopt)
            mus.set_fiber_damping(fiber_damping)
            mus.upd_TendonForceLengthCurve().set_strain_at_one_norm_force(
                float(p[INDEX['tendon_strain_at_fmax']]))
            if match_force_velocity:
                fv = mus.upd_ForceVelocityCurve()
                fv.set_isometric_slope(1.0 + 1.0 / float(aux[i_k]))
                fv.set_max_eccentric_velocity_force_multiplier(
                    float(p[INDEX['fv_eccentric_asymptote']]))
            # closers pull towards +x from a point above, openers towards -x from below
            mus.addNewPathPoint('origin', m.getGround(),
                                osim.Vec3(sign * float(aux[i_mtu]), 0.0, 0.0))
            mus.addNewPathPoint('insertion', body, osim.Vec3(0.0))
            m.addForce(mus)
            self.muscles[muscle] = mus
        self.controller = osim.PrescribedController()
        self.controller.setName('excitation')
        self.excitation = {}
        for muscle, mus in self.muscles.items():
            self.controller.addActuator(mus)
            self.controller.prescribeControlForActuator(muscle, osim.Constant(0.05))
        m.addController(self.controller)
        self.model = m
        self._solve_activations()
        # the bite on the bars holds the jaw still: Fstart, or more where Millard's passive
        # force alone exceeds our static closer force (activation at Millard's minimum)
        self.hold_force_n = self.static_forces_n['closer'] - self.static_forces_n['opener']
        bite = osim.PrescribedForce('bite', body)
        bite.setPointIsInGlobalFrame(True)
        bite.setForceIsInGlobalFrame(True)
        fx = osim.PiecewiseLinearFunction()
        fx.addPoint(0.0, -self.hold_force_n)
        fx.addPoint(static_s, -self.hold_force_n)
        fx.addPoint(static_s + 1e-9, 0.0)
        fx.addPoint(10.0, 0.0)
        bite.setForceFunctions(fx, osim.Constant(0.0), osim.Constant(0.0))
        m.addForce(bite)

    def _solve_activations(self) -> None:
        """Bisect each muscle's activation to its static force (they do not interact)."""
        state = self.model.initSystem()

        def forces(activations):
            for muscle, a in activations.items():
                self.muscles[muscle].setActivation(state, a)
            self.model.equilibrateMuscles(state)
            self.model.realizeDynamics(state)
            return {k: self.muscles[k].getTendonForce(state) for k in self.muscles}

        lo = {k: 0.01 for k in self.muscles}     # Millard's minimum activation
        hi = {k: 1.0 for k in self.muscles}
        for _ in range(40):
            mid = {k: 0.5 * (lo[k] + hi[k]) for k in self.muscles}
            f = forces(mid)
            for k in self.muscles:
                lo[k], hi[k] = (mid[k], hi[k]) if f[k] < self.target_n[k] else (lo[k], mid[k])
        self.activation = {k: 0.5 * (lo[k] + hi[k]) for k in self.muscles}
        self.static_forces_n = forces(self.activation)
        self.at_minimum_activation = [k for k in self.muscles
                                      if self.static_forces_n[k] > 1.001 * self.target_n[k]]
        for muscle, a in self.activation.items():
            self.muscles[muscle].set_default_activation(a)
            self.controller.prescribeControlForActuator(muscle, osim.Constant(a))

    def simulate(self, duration_s: float):
        """
        Run the forward simulation for ``duration_s`` (static phase included).

        This is the part the benchmark times: initSystem, the muscle equilibrium at the
        static bite, and the integration.  Returns the Manager.
        """
        state = self.model.initSystem()
        for muscle, a in self.activation.items():
            self.muscles[muscle].setActivation(state, a)
        self.model.equilibrateMuscles(state)
        manager = osim.Manager(self.model)
        manager.setIntegratorAccuracy(ACCURACY)
        state.setTime(0.0)
        manager.initialize(state)
        manager.integrate(duration_s)
        return manager

    def impact(self, manager, travel_m: float):
        """Return (time after release [s], velocity [m/s]) where the jaw first reaches travel."""
        table = manager.getStatesTable()
        t = np.array(table.getIndependentColumn())
        q = table.getDependentColumn(Q_PATH).to_numpy()
        u = table.getDependentColumn(U_PATH).to_numpy()
        above = np.nonzero(q >= travel_m)[0]
        if above.size == 0 or above[0] == 0:
            return math.nan, math.nan
        i = above[0]
        h = t[i] - t[i - 1]
        lo_s, hi_s = 0.0, 1.0
        for _ in range(60):   # cubic Hermite in position between the two recorded steps
            s = 0.5 * (lo_s + hi_s)
            x = ((2 * s ** 3 - 3 * s ** 2 + 1) * q[i - 1]
                 + (s ** 3 - 2 * s ** 2 + s) * h * u[i - 1]
                 + (-2 * s ** 3 + 3 * s ** 2) * q[i] + (s ** 3 - s ** 2) * h * u[i])
            lo_s, hi_s = (s, hi_s) if x < travel_m else (lo_s, s)
        s = 0.5 * (lo_s + hi_s)
        return t[i - 1] + s * h - self.static_s, u[i - 1] + s * (u[i] - u[i - 1])


def closer_tendon_strains(params, force_n: float) -> tuple[float, float]:
    """Return the closer tendon strain at ``force_n``: (Millard's curve as set up here, ours)."""
    p = np.asarray(params, dtype=np.float64)
    curve = osim.TendonForceLengthCurve()
    curve.set_strain_at_one_norm_force(float(p[INDEX['tendon_strain_at_fmax']]))
    f_norm = force_n / float(p[INDEX['closer_fmax']])
    lo, hi = 1.0, 1.5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if curve.calcValue(mid) < f_norm else (lo, mid)
    shape = float(p[INDEX['tendon_shape']])
    ours = (float(p[INDEX['tendon_strain_at_fmax']])
            * math.log(1.0 + f_norm * (math.exp(shape) - 1.0)) / shape)
    return lo - 1.0, ours
