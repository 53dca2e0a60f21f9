"""
Derived measures on synthetic trials with a known truth (no bag, no ROS).

The impact velocity from the noisy position: plain differencing overestimates it, the
one-sided local polynomial does not, and its uncertainty covers the truth as often as a
standard uncertainty should.
"""

import math

import numpy as np
import pytest

from jaw_sim_pkg import model
from jaw_sim_pkg.analysis import measures as M

DT = 1e-4                     # the rig's 10 kHz
POSITION_NOISE_M = 2e-6       # the rig's position sensor (noise on)
RESOLUTION_M = 1e-6


def _sensor(x, rng):
    """The rig's position sensor: white noise, then quantization."""
    return np.round((x + POSITION_NOISE_M * rng.standard_normal(x.size)) / RESOLUTION_M) \
        * RESOLUTION_M


@pytest.fixture(scope='module')
def model_trials():
    """Noise-free lower-bar trajectories of 8 conditions (the Fig. 5 set) and their truth."""
    conds = [model.Condition(f, mo, td) for f in (40.0, 100.0) for mo in (0.0245, 0.0335)
             for td in (0.0011, 0.0037)]
    return model.simulate_batch(conds, t_max_s=0.05)


def _analytic(v0=0.05, a=30.0, travel=0.0037, t_pre=0.005):
    """
    Return a bar accelerating uniformly from release until it hits a stiff end stop.

    Truth: the impact time and velocity in closed form.
    """
    t = np.arange(-round(t_pre / DT), round(0.03 / DT)) * DT
    t_imp = (-v0 + math.sqrt(v0 ** 2 + 2 * a * travel)) / a
    v_imp = v0 + a * t_imp
    x = np.where(t < 0, 0.0, v0 * t + 0.5 * a * t ** 2)
    after = t > t_imp
    tau = 2e-4                 # the end stop: the bar stops within a fraction of a ms
    x[after] = travel + v_imp * tau * (1 - np.exp(-(t[after] - t_imp) / tau))
    return t, x, t_imp, v_imp


def test_plain_differencing_overestimates_the_impact_velocity_and_the_fit_does_not():
    rng = np.random.default_rng(7)
    t, x, t_imp, v_imp = _analytic()
    plain, est, sd = [], [], []
    for _ in range(300):
        xn = _sensor(x, rng)
        imp = M.impact(t, xn, 0.0037, noise_sd_m=M.noise_sd(t, xn))
        est.append(imp.velocity.value)
        sd.append(imp.velocity.sd)
        plain.append(M.plain_impact_velocity(t, xn, 0.0037))
    est, sd, plain = map(np.array, (est, sd, plain))
    se_plain = plain.std(ddof=1) / math.sqrt(plain.size)
    # plain differencing: the peak of the noise rides on the velocity, by several SDs
    assert plain.mean() - v_imp > 0.02
    assert plain.mean() - v_imp > 10 * se_plain
    # the local polynomial: no bias beyond a tenth of its own uncertainty ...
    assert abs(est.mean() - v_imp) < 0.1 * sd.mean()
    # ... and an uncertainty that means what it says
    pull = (est - v_imp) / sd
    assert 0.85 < pull.std() < 1.2
    assert 0.90 < np.mean(np.abs(pull) < 2.0) < 0.99
    # the impact time too
    imp = M.impact(t, _sensor(x, rng), 0.0037)
    assert abs(imp.time.value - t_imp) < 4 * imp.time.sd + 1e-6


def test_impact_velocity_on_the_models_trajectories(model_trials):
    rng = np.random.default_rng(11)
    pulls, plain_excess = [], []
    for tr in model_trials:
        t, x = tr.t, tr['lower_bar_position_m']
        truth = tr.impact_velocity_m_s
        # noise-free: what is left is the window's bias, documented as <= 3 mm/s
        exact = M.impact(t, x, tr.condition.travel_m)
        assert abs(exact.velocity.value - truth) < 3e-3
        assert abs(exact.time.value - tr.impact_time_s) < 2e-5
        for _ in range(25):
            xn = _sensor(x, rng)
            imp = M.impact(t, xn, tr.condition.travel_m, noise_sd_m=M.noise_sd(t, xn))
            pulls.append((imp.velocity.value - truth) / imp.velocity.sd)
            plain_excess.append(M.plain_impact_velocity(t, xn, tr.condition.travel_m) - truth)
    pulls = np.array(pulls)
    assert np.mean(np.abs(pulls) < 2.0) > 0.88
    assert abs(pulls.mean()) < 0.3
    assert np.mean(plain_excess) > 0.02


def test_no_impact_when_the_bar_never_reaches_the_travel():
    t, x, _, _ = _analytic(travel=0.0037)
    assert M.impact(t, x, 0.02) is None
    assert math.isnan(M.plain_impact_velocity(t, x, 0.02))


def _decay(f0=100.0, tau=3e-3, noise=0.2, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(-50, 300) * DT
    f = np.where(t < 0, f0, f0 * np.exp(-np.maximum(t, 0) / tau))
    return t, f + noise * rng.standard_normal(t.size), f0, tau


def test_force_decay_times_and_travel_at_zero_force():
    a = 40.0
    hits = {k: 0 for k in ('time_to_50pct_s', 'time_to_10pct_s', 'time_to_zero_force_s',
                           'travel_at_zero_force_m')}
    runs = 60
    noise = []
    for seed in range(runs):
        t, f, f0, tau = _decay(seed=seed)
        x = np.where(t < 0, 0.0, 0.5 * a * t ** 2)
        x = _sensor(x, np.random.default_rng(1000 + seed))
        m = M.trial_measures(t, f, x, travel_m=0.05, force_at_release_n=f0)
        zero_level = m['zero_force_level_n'].value
        # the noise floor: 3 SDs of 0.2 N is 0.6 N, below 1 % of 100 N
        assert zero_level == pytest.approx(1.0)
        truth = {'time_to_50pct_s': tau * math.log(2), 'time_to_10pct_s': tau * math.log(10),
                 'time_to_zero_force_s': tau * math.log(f0 / zero_level)}
        truth['travel_at_zero_force_m'] = 0.5 * a * truth['time_to_zero_force_s'] ** 2
        for k, v in truth.items():
            est = m[k]
            assert est.sd > 0
            hits[k] += abs(est.value - v) < 3 * est.sd
        noise.append(m['force_noise_sd_n'].value)
        decay = m['decay_90_10_s']
        assert abs(decay.value - tau * math.log(9)) < 4 * decay.sd + 2e-6
    # a 3-SD interval misses rarely; the first crossing of a noisy signal below a level
    # comes a little early, which the local line's SD must cover too
    for k, n in hits.items():
        assert n >= 0.85 * runs, (k, n)
    assert np.mean(noise) == pytest.approx(0.2, rel=0.05)


def test_zero_force_is_not_reached_by_noise_alone():
    # a bite that falls to 3 N only, with 0.3 N of noise: never "zero force", never an impact
    t = np.arange(-50, 300) * DT
    rng = np.random.default_rng(3)
    f = np.where(t < 0, 40.0, 3.0 + 37.0 * np.exp(-np.maximum(t, 0) / 2e-3))
    f = f + 0.3 * rng.standard_normal(t.size)
    m = M.trial_measures(t, f, np.zeros_like(t), travel_m=0.003)
    assert m['zero_force_level_n'].value == pytest.approx(0.9, rel=0.3)   # 3 SDs > 1 % of 40
    assert math.isnan(m['time_to_zero_force_s'].value)
    assert math.isnan(m['travel_at_zero_force_m'].value)
    assert math.isnan(m['impact_velocity_m_s'].value)
    assert math.isfinite(m['time_to_50pct_s'].value)


def test_smooth_velocity_follows_a_known_ramp():
    rng = np.random.default_rng(5)
    t = np.arange(0, 400) * DT
    v = 0.1 + 20.0 * t
    x = 0.1 * t + 10.0 * t ** 2
    est = M.smooth_velocity(t, _sensor(x, rng))
    inner = slice(20, -20)
    assert np.sqrt(np.mean((est[inner] - v[inner]) ** 2)) < 0.02
    plain = np.diff(_sensor(x, rng)) / DT
    assert np.std(plain - v[1:]) > 2 * np.std(est[inner] - v[inner])
