"""The on-disk cache of compiled functions follows every compiled file, not only a function's own."""

import shutil

from spikearm import _jit
from spikearm.engine import kernel
from spikearm.loop import controllers, coupling
from spikearm.robot import model


def test_every_compiled_function_is_stamped_with_the_whole_package():
    for f in (kernel.network_step, coupling.coupled_step, controllers.snn_loop, model.spid_step):
        locator = f._cache._impl.locator
        assert type(locator).__name__.startswith("Package"), f
        assert locator.get_source_stamp() == _jit.compiled_sources_digest()


def test_editing_an_inlined_file_changes_the_stamp_of_its_callers(tmp_path):
    copy = tmp_path / "spikearm"
    shutil.copytree(_jit.PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = _jit.compiled_sources_digest(copy)
    kernel_py = copy / "engine" / "kernel.py"
    kernel_py.write_text(kernel_py.read_text().replace("SYN_FLOOR_A = 1e-21", "SYN_FLOOR_A = 1e-22"))
    edited = _jit.compiled_sources_digest(copy)
    assert edited != before
    (copy / "cli" / "common.py").write_text((copy / "cli" / "common.py").read_text() + "\n# not compiled\n")
    assert _jit.compiled_sources_digest(copy) == edited  # a file without compiled code does not count
