"""The ring controller as a plug-in rule with one window metric, the mean speed (the same
number as the SPEC 3 metric `speed`), for tests/test_plugin_registry.py."""
import taichi as ti

import tiring
from tiring.kernels.common import desired_inputs


@ti.func
def desired(sw: ti.template(), s, k):
    desired_inputs(sw, s, k)


@ti.func
def sample(sw: ti.template(), s):
    total = 0.0
    for i in range(sw.N):
        v = sw.vel[s, i]
        total += ti.sqrt(v.dot(v))
    sw.speed_copy[s] += ti.cast(total / sw.N, ti.f64)


PLUGINS = [tiring.Rule(
    name="ringcopy", desired=desired, label="Ring (copy)", sample=sample,
    metrics=(tiring.WindowMetric("speed_copy", "length/s", "mean speed over the window, again"),))]
