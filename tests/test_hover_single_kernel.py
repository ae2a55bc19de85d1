"""The hover env's single-env compiled step (smc_gym.dynamics.hover_kernel.Stepper): actuators
and RK4 in one call give the pure-Python hooks' floats, bit for bit, in every actuator setting;
and the stepper alone integrates the plant under a given input with the same floats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smc_gym import jit
from smc_gym.backend import ARRAY, SCALAR
from smc_gym.dynamics import hover as hv
from smc_gym.dynamics.integrators import rk4
from smc_gym.envs.hover import QuanserHoverEnv

needs_numba = pytest.mark.skipif(not jit.available(), reason="numba not installed")

SETTINGS = [
    ("hover_track", {}),  # torque command, 24 V clip
    ("hover_motor_off", {"action_mode": "voltage", "motor_off_time": 0.0}),  # motor 1 off from the start
    ("hover_train", {"motor_tau": 0.02, "mass_time": 0.0, "failed_motor": 3, "motor_off_time": 0.0}),
    ("hover_mass_manual", {"variant": "paper_literal", "bias_voltage": 3.0}),  # no clip, pushes
]


def _python_step(env, t, x, a, aux):
    """The pure-Python hooks of one step: actuators, then RK4 of the plant."""
    u, aux2 = env._actuate(a, t, list(aux), env._ep, SCALAR)  # a fresh aux list: the Python path
    return u, aux2, rk4(env._deriv_fn(env._ep, SCALAR), t, x, u, env.dt, env.substeps)


@needs_numba
@pytest.mark.parametrize("scenario, kwargs", SETTINGS)
def test_compiled_actuate_and_step_equal_python(monkeypatch, scenario, kwargs):
    monkeypatch.setenv(jit.ENV_VAR, "on")
    env = QuanserHoverEnv(scenario=scenario, **kwargs)
    env.reset(seed=1)
    st = env._stepper
    assert st is not None
    rng = np.random.default_rng(0)
    m = env.action_space.shape[0]
    hi = np.asarray(env.action_high())
    for t in (0.0, 0.5, 31.2, 43.7):  # before/after the events, inside pushes of the fixed train
        x = (rng.uniform(-0.5, 0.5, 6)).tolist()
        aux = rng.uniform(-3.0, 3.0, 10).tolist()
        a = (rng.uniform(-1.5, 1.5, m) * np.minimum(hi, 30.0)).tolist()  # beyond the clip too
        u_py, aux_py, x_py = _python_step(env, t, x, a, aux)
        x_c, u_c, aux_c = st.step_actuated(t, x, a, aux)  # the compiled path: actuators + RK4
        assert list(u_c) == list(u_py) and u_c.mass_on == u_py.mass_on
        assert aux_c == aux_py
        assert x_c == x_py
        assert st(t, x, u_c) == x_py  # the plant alone, under the compiled input
        assert st(t, x, u_py) == x_py  # and under the Python one


def test_motor_voltages_array_equal_scalar():
    rng = np.random.default_rng(2)
    V = [rng.uniform(-40.0, 40.0, 5) for _ in range(4)]
    P = [rng.uniform(-20.0, 20.0, 5) for _ in range(4)]
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.4])
    for vlim, t_off, failed, lag in ((24.0, 0.15, 2, 0.3), (math.inf, math.inf, 0, -1.0), (10.0, 0.0, 3, 0.0)):
        va = hv.motor_voltages(*V, t, vlim, t_off, failed, lag, *P, ARRAY)
        for i in range(5):
            vs = hv.motor_voltages(*(v[i] for v in V), t[i], vlim, t_off, failed, lag, *(p[i] for p in P), SCALAR)
            assert [float(c[i]) for c in va] == list(vs)
        if vlim < math.inf and lag < 0.0:
            assert max(abs(float(c.max())) for c in va) <= vlim
    # failed motor at 0 V once t >= t_off, its lag decaying from the previous voltage
    v = hv.motor_voltages(5.0, 5.0, 5.0, 5.0, 1.0, 24.0, 0.5, 1, 0.25, 4.0, 4.0, 4.0, 4.0)
    assert v == (4.25, 3.0, 4.25, 4.25)
