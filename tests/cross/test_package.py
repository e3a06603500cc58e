"""The package's lazy namespace: every public name resolves, nothing heavy is imported early,
and a submodule named like a public function does not replace the function."""

from __future__ import annotations

import subprocess
import sys

import lyapcert


def test_every_public_name_resolves():
    for name in lyapcert.__all__:
        assert getattr(lyapcert, name) is not None, name
    assert set(lyapcert.__all__) <= set(dir(lyapcert))


def test_importing_the_rollout_submodule_first_keeps_the_rollout_function():
    code = (
        "import lyapcert.fit, lyapcert.rollout, lyapcert\n"  # the submodule is imported before the name is used
        "from lyapcert.rollout import rollout\n"
        "assert callable(lyapcert.rollout) and lyapcert.rollout is rollout, lyapcert.rollout\n"
        "import sys; assert 'torch' in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_bare_import_loads_neither_torch_nor_casadi():
    code = "import sys, lyapcert; assert 'torch' not in sys.modules and 'casadi' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
