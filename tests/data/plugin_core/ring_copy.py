"""The ring controller as a plug-in rule with one window metric, the mean speed (the same
number as the SPEC 3 metric `speed`), for tests/test_plugin_registry.py."""
import taichi as ti

import tiring
from tiring.kernels.common import desired_inputs


@ti.func
def desired(state: ti.template(), s, k):
    desired_inputs(state, s, k)


@ti.func
def sample(state: ti.template(), s):
    total = 0.0
    for i in range(state.N):
        v = state.vel[s, i]
        total += ti.sqrt(v.dot(v))
    state.speed_copy[s] += ti.cast(total / state.N, ti.f64)


PLUGINS = [tiring.Rule(
    name="ringcopy", desired=desired, label="Ring (copy)", sample=sample,
    metrics=(tiring.WindowMetric("speed_copy", "length/s", "mean speed over the window, again"),))]
