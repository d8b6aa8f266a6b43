"""The registry of avoidance methods and the files under tiring/kernels/avoid/ agree."""
import pathlib

import tiring
from tiring import registry


def test_registry_and_files_agree():
    folder = pathlib.Path(tiring.__file__).parent / "kernels" / "avoid"
    files = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    assert files == set(registry.METHODS)


def test_every_module_has_the_interface():
    for name, method in registry.METHODS.items():
        mod = method.module()
        assert isinstance(mod.NEEDS_NEIGHBOURS, bool), name
        assert callable(mod.avoid), name


def test_every_method_has_a_stage():
    """The engine runs every method through its stage (tiring.stage): CBC's own, the default."""
    for name, method in registry.METHODS.items():
        stage = method.stage_class()
        for attr in ("chunk", "advance", "extra", "control"):
            assert hasattr(stage, attr), (name, attr)
    assert registry.get("cbc").stage_class().__name__ == "CBCStage"
    assert registry.get("orca").stage_class().__name__ == "KernelStage"
    assert registry.available() == list(registry.METHODS)


def test_import_does_not_start_taichi():
    import subprocess
    import sys

    code = "import tiring, sys; tiring.Params(); assert 'taichi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
