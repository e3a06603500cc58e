"""Optional dependencies: import them on demand, or say which extra installs them.

What only one feature needs is an extra of ``pyproject.toml`` (``export``: ``onnx`` and
``onnxruntime``, for the ONNX export and for reading ONNX files into the verifiers). A call
that needs one imports it through :func:`require`, so that its absence is one clear
:class:`~lyapcert.errors.MissingDependencyError` with the command that installs it, not an
``ImportError`` from deep inside.
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import MissingDependencyError

#: The command that installs the ``export`` extra.
INSTALL = 'pip install "lyapcert[export]"'


def require(*modules: str, purpose: str, alternative: str = "", install: str = INSTALL) -> list[Any]:
    """The imported ``modules``, in order.

    Raises:
        MissingDependencyError: some are not installed; the message names them, ``purpose``,
            the ``install`` command and ``alternative`` (another way out), if given.
    """
    found, missing = [], []
    for name in modules:
        try:
            found.append(importlib.import_module(name))
        except ImportError:
            missing.append(name)
    if missing:
        raise MissingDependencyError(
            f"{purpose} needs the package{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)}, which {'are' if len(missing) > 1 else 'is'} not installed; "
            f"{install}" + (f"; {alternative}" if alternative else "")
        )
    return found
