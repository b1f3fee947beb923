# SPDX-License-Identifier: GPL-3.0-or-later
"""The native library ``tqlbo``, imported on first use.

The extension ships ``tqlbo`` as a wheel that Blender unpacks into its extensions'
site-packages when the add-on is installed. Nothing imports it at registration time, so the
add-on still registers (and can say what is wrong) when the wheel is missing or was built for
another platform or Python.
"""

_module = None
_error = None


def errors(tqlbo):
    """The exceptions ``tqlbo`` raises for bad input or a failed solve, for ``except`` clauses:
    ``MeshError`` (a ``ValueError``, naming the face or vertex), ``SolverError``,
    ``InternalError`` (a caught Rust panic) and ``ValueError`` (a bad parameter). Operators
    report them and cancel; nothing else is caught (a bug must show its traceback)."""
    # LEAD-MERGE: tqlbo.Error — once the binding's base class is merged, this is
    # ``(tqlbo.Error, ValueError)`` and the fallback below goes.
    base = getattr(tqlbo, "Error", None)
    if base is not None:
        return (base, ValueError)
    return (tqlbo.MeshError, tqlbo.SolverError, tqlbo.InternalError, ValueError)


class NativeUnavailable(RuntimeError):
    """``tqlbo`` cannot be imported; the message is meant for the report area."""


def load():
    """Return the ``tqlbo`` module, or raise :class:`NativeUnavailable` with a readable message."""
    global _module, _error
    if _module is None:
        try:
            import tqlbo
        except ImportError as ex:
            _error = (
                "TQ Laplacian: the native library 'tqlbo' could not be loaded "
                f"({type(ex).__name__}: {ex}). The extension supports Linux x86-64 with Python 3.11+; "
                "reinstall it from the zip built for this platform"
            )
            raise NativeUnavailable(_error) from ex
        _module = tqlbo
    return _module


def load_or_report(operator):
    """``tqlbo`` for an operator's ``execute``/``invoke``, or ``None`` after reporting why it is
    missing (the operator then returns ``{'CANCELLED'}``)."""
    try:
        return load()
    except NativeUnavailable as ex:
        operator.report({'ERROR'}, str(ex))
        return None


def available():
    """True when ``tqlbo`` imports (tries once)."""
    try:
        load()
    except NativeUnavailable:
        return False
    return True


def status():
    """One line for the preferences: the library version or why it is missing."""
    if available():
        return f"Native library tqlbo {_module.__version__}"
    return _error
