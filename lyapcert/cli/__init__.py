"""The ``lyapcert`` command: one entry point (:func:`main`), one module per sub-command.

* ``lyapcert fit`` (:mod:`.fit`) -- train a stable field on demonstrations and save it;
* ``lyapcert diagnose`` (:mod:`.diagnose`) -- radial contradictions and alignment of demonstrations;
* ``lyapcert audit`` (:mod:`.audit`) -- falsification audit (and ``--certify``: proof) of a saved model;
* ``lyapcert export`` (:mod:`.export`) -- the saved field as C, ONNX or a CasADi Function, checked against the model;
* ``lyapcert bench`` (:mod:`.bench`) -- the sweep over (energy, shape, seed) cells;
* ``lyapcert tables`` (:mod:`.tables`) -- the paper's tables from ``bench`` output directories;
* ``lyapcert roa`` (:mod:`.roa`) -- a certified region of attraction of a given system;
* ``lyapcert verify-onnx`` (:mod:`.verify_onnx`) -- a VNN-LIB property of an ONNX network (VNN-COMP's answer).

Each sub-command module declares ``HELP``, ``DESCRIPTION``, ``configure(parser)`` and
``run(args) -> exit status``. A :class:`~lyapcert.errors.LyapcertError` ends any of them with
one line ``lyapcert <command>: error: <message>`` on stderr and exit status 2
(:func:`~lyapcert.cli.common.run_command`). ``python -m lyapcert.cli`` is ``lyapcert``.

The sub-command modules import torch and CasADi, which takes a second or more; they are
imported inside :func:`main`, so that Ctrl-C during that start-up ends with the one line
``lyapcert: interrupted`` and exit status 130 too, not a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Sequence
from types import ModuleType
from typing import Any, NoReturn

#: The sub-commands, in the order ``lyapcert --help`` lists them; each is the module of its name
#: (``-`` written ``_``).
COMMANDS = ("fit", "diagnose", "audit", "export", "bench", "tables", "roa", "verify-onnx")


#: What exit status 1 means for each sub-command (it ran to the end, but what it checks failed);
#: every command exits 0 on success, 2 on a usage or input error (one line on stderr, before
#: any long work) and 130 when interrupted (Ctrl-C). Printed by each command's ``--help``.
EXIT_ONE = {
    "fit": "a demonstration's rollout did not converge",
    "diagnose": None,
    "audit": "a counterexample was found (or --certify found one, or --global refuted an obligation)",
    "export": "the artefact differs from the model beyond the check's tolerance",
    "bench": "a cell failed",
    "tables": None,
    "roa": "no sublevel set was certified (the folder holds the verdict)",
    "verify-onnx": "sat: a counterexample was found",
}
#: Exit statuses past 2 of the sub-commands that have them.
EXIT_MORE = {"verify-onnx": "; 3 unknown; 4 timeout"}


def exit_statuses(command: str) -> str:
    """The exit statuses of ``lyapcert COMMAND``, as its ``--help`` states them."""
    one = EXIT_ONE.get(command)
    return (
        "Exit status: 0 done"
        + (f"; 1 {one}" if one else "")
        + "; 2 a usage or input error (one line on stderr, nothing long run)"
        + EXIT_MORE.get(command, "")
        + "; 130 interrupted."
    )


def command_modules() -> dict[str, ModuleType]:
    """Sub-command name -> its module (imported on the first call: torch, CasADi)."""
    return {name: importlib.import_module(f".{name.replace('-', '_')}", __name__) for name in COMMANDS}


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line, ``<prog>: error: <message> (see
    <prog> --help)``, with exit status 2, like every other user mistake."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from .common import HelpFormatter

    parser = OneLineParser(
        prog="lyapcert",
        description="Lyapunov certificates of stable dynamical systems learned from demonstrations.",
        epilog="Exit status: 0 done; 1 the command ran but what it checks failed (see COMMAND --help); 2 a usage or "
        "input error (one line on stderr, nothing long run); 130 interrupted (Ctrl-C).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)
    for name, module in command_modules().items():
        description = f"{module.DESCRIPTION} {exit_statuses(name)}"
        p = sub.add_parser(name, help=module.HELP, description=description, formatter_class=HelpFormatter)
        module.configure(p)
        p.set_defaults(handler=module.run)
    return parser


def _interrupted_at_start_up(signum: int, frame: object) -> None:
    """SIGINT while the sub-commands are imported: one line, status 130, at once."""
    sys.stderr.write("lyapcert: interrupted\n")
    sys.stderr.flush()
    os._exit(130)


def _exit_on_interrupt() -> Any:
    """Make SIGINT end the process at once (:func:`_interrupted_at_start_up`) while torch,
    CasADi and numpy are imported, and return the handler to restore (None off the main thread,
    where no handler can be set).

    A ``KeyboardInterrupt`` raised inside a C extension's import does not reach :func:`main`
    intact: numpy turns it into an ``ImportError`` ("PyCapsule_Import could not import module
    'datetime'"), and the command ended with that traceback and status 1 (seen 0.1 s into
    ``lyapcert fit``). Nothing is written during the imports, so exiting there is safe.
    A SIGINT that the process inherited as ignored (a shell's background job) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        return None
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:  # inherited (a background job, nohup): keep it
        return None
    return signal.signal(signal.SIGINT, _interrupted_at_start_up)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``lyapcert ARGV...`` (default ``sys.argv[1:]``) and return its exit status; the
    handler sees ``args.command_line``, the command as typed, and ``args.as_program``: whether
    this is the ``lyapcert`` program (``argv`` not given: the console script, ``python -m
    lyapcert.cli``), not a call ``main([...])`` inside a notebook or a script."""
    as_program = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = _exit_on_interrupt()
    try:
        parser = build_parser()  # imports the sub-commands, and with them torch and CasADi
        from .common import run_command
    except KeyboardInterrupt:  # raised by hand, or off the main thread
        print("lyapcert: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    from .common import join_number_lists

    try:
        args = parser.parse_args(join_number_lists(argv))
    except SystemExit as exc:  # --help (0) or a usage error (2, one line already printed)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    args.command_line = " ".join(["lyapcert", *argv])
    args.as_program = as_program
    return run_command(args.command, args.handler, args)
