"""tiring-socialforce: a worked example of a tiring plug-in (docs/METHODS.md in tiring).

- method ``social``: the social force model of Helbing and Molnar (1995) as an avoidance F
  (``social.py``: reference, formula and the mapping to tiring's parameters);
- rule ``flock``: a Reynolds (1987) flocking rule as the desired input u*, with the polarisation
  as an extra window metric (``flock.py``).

The package advertises both in the entry point group ``tiring.methods`` (pyproject.toml), so an
installed copy is found by name: ``tiring run --algorithm social``, ``rule = "flock"`` in a
grid. Importing this module imports neither Taichi nor the kernels: the functions are named as
"module:function" and imported when tiring compiles a kernel.
"""
import tiring

__version__ = "0.1.0"

SOCIAL = tiring.Method(
    name="social",
    avoid="tiring_socialforce.social:avoid",
    caut_min=1e-4,  # the useful repulsions are far below a_max: the attraction is ~1e-3 length/s^2
    caut_max=1.0,
    caut_scale="log",
    caut_meaning="repulsion at contact as a fraction of a_max (A = c_r a_max; range B = l_r / 4)",
    caut_short="repulsion / a_max",
    label="Social force",
    t_end=32000.0,  # a force method, run as long as potential and gyro (SPEC 1)
    needs_neighbours=True,
    counters=(tiring.Counter("near_misses",
                             "social force agent-steps with a neighbour closer than D_s = 2.1 r"),),
)

FLOCK = tiring.Rule(
    name="flock",
    desired="tiring_socialforce.flock:desired",
    label="Flocking (Reynolds)",
    needs_neighbours=True,
    metrics=(tiring.WindowMetric("polarisation", "1",
                                 "mean polarisation |sum_i v_i/|v_i|| / N over the window"),),
    sample="tiring_socialforce.flock:sample",
)

PLUGINS = [SOCIAL, FLOCK]
