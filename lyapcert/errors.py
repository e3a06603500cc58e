"""Exceptions raised by lyapcert.

Each subclasses the built-in exception a caller would expect (``ValueError`` for bad
values, ``KeyError``-like lookups as ``ValueError`` with the valid names listed), in the
manner of python-control's ``ControlDimension(ValueError)``. Messages say what was
expected and what was received.
"""

from __future__ import annotations


class LyapcertError(Exception):
    """Base class of every lyapcert exception."""


class DimensionError(LyapcertError, ValueError):
    """An array has the wrong shape or the state dimension does not match."""


class InvalidInputError(LyapcertError, ValueError):
    """An input value is not acceptable (non-finite, wrong dtype, too few samples, ...)."""


class UnknownNameError(LyapcertError, ValueError):
    """A name (energy family, LASA shape, option) is not one of the valid ones."""


class DataError(LyapcertError, ValueError):
    """Demonstration data are inconsistent (no common target, mismatched lengths, ...)."""


class TrainingDivergedError(LyapcertError, RuntimeError):
    """The training loss became non-finite."""


class ModelFileError(LyapcertError, ValueError):
    """A saved model file cannot be read or does not hold what lyapcert wrote."""


class MissingCapabilityError(LyapcertError, TypeError):
    """An object lacks a declared capability that the call needs (a closed-form gradient,
    a structural gradient bound, Gram form, a fit method): the message names the capability,
    the object and what it does support."""


class SweepInUseError(LyapcertError, RuntimeError):
    """Another sweep holds the output directory's lock (:func:`lyapcert.bench.store.sweep_lock`);
    the message names the lock file and the ``--wait`` flag."""


class MissingDependencyError(LyapcertError, ImportError):
    """An optional package that the call needs is not installed (the ONNX export needs
    ``onnx``, its check ``onnxruntime``): the message names the packages and the command that
    installs them, ``pip install "lyapcert[export]"``."""


class BuildError(LyapcertError, RuntimeError):
    """Compiling an exported C file failed, or no C compiler was found: the message names the
    compiler command (or the ones looked for) and the first lines of its error output."""


class UnsupportedTorchError(InvalidInputError):
    """A torch module given to :func:`lyapcert.verify.from_torch` uses a layer, function or
    method that the converter does not cover; the message names it and lists what is covered."""


class UnsupportedOnnxError(InvalidInputError):
    """An ONNX graph given to :func:`lyapcert.verify.from_onnx` holds nodes that the converter
    does not cover; the message names every one (op type, node name, domain) and lists what is
    covered."""


class VnnlibError(InvalidInputError):
    """A VNN-LIB property file given to ``lyapcert verify-onnx`` uses what the reader does not
    cover, or is malformed; the message names the construct and its line."""


class FileWriteError(LyapcertError, OSError):
    """A file could not be written (no space left, permission denied, a read-only file
    system): the message names the file, the cause, and that the previous file, if any, was
    kept (:mod:`lyapcert.atomic` writes to a temporary file and renames it)."""


class StaleReportError(LyapcertError, ValueError):
    """A report (audit, certificate, global proof) is about other weights than the model it
    is read with: the message names both hashes and the command that makes a fresh report."""
