"""The registry of avoidance methods and rules, and the files under tiring/kernels/avoid/, agree;
the built-ins meet the same contract as a plug-in (docs/METHODS.md)."""
import dataclasses
import pathlib

import tiring
from tiring import registry


def test_registry_and_files_agree():
    """Every module under kernels/avoid/ is a registered built-in, and every built-in method's
    avoid lives in its own module there."""
    folder = pathlib.Path(tiring.__file__).parent / "kernels" / "avoid"
    files = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    builtin_methods = {n for n in registry.METHODS if n in registry.BUILTIN}
    assert files == builtin_methods
    for name in builtin_methods:
        assert registry.METHODS[name].avoid == f"tiring.kernels.avoid.{name}:avoid"


def test_builtins_pass_the_plugin_checks():
    """No private path: each built-in declaration passes check_method / check_rule, and its
    functions resolve to Taichi functions."""
    for name in registry.BUILTIN:
        obj = registry.METHODS.get(name) or registry.RULES[name]
        if isinstance(obj, registry.Method):
            registry.check_method(obj)
            assert obj.avoid_func()._is_taichi_function, name
            assert isinstance(obj.needs_neighbours, bool)
        else:
            registry.check_rule(obj)
            assert obj.desired_func()._is_taichi_function, name
    assert registry.DEFAULT_RULE in registry.RULES


def test_every_method_has_a_stage():
    """The engine runs every method through its stage (tiring.stage): CBC's own, the default."""
    for name, method in registry.METHODS.items():
        stage = method.stage_class()
        for attr in ("chunk", "advance", "extra", "control"):
            assert hasattr(stage, attr), (name, attr)
    assert registry.get("cbc").stage_class().__name__ == "CBCStage"
    assert registry.get("orca").stage_class().__name__ == "KernelStage"


def test_builtin_counters_are_result_fields():
    """Every counter a built-in declares is a Result field and a store metric (METRICS)."""
    from tiring.result import METRICS, Result

    fields = {f.name for f in dataclasses.fields(Result)}
    counters = registry.counters_of()
    assert {"brakes", "lp3", "fallbacks"} <= set(counters)
    assert set(counters) <= fields and set(counters) <= set(METRICS)


def test_import_does_not_start_taichi():
    import subprocess
    import sys

    code = "import tiring, sys; tiring.Params(); assert 'taichi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
