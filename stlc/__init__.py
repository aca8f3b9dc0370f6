"""stlc: a Signal Temporal Logic specification language and compiler toolkit for robot planning.

    >>> import stlc
    >>> doc = stlc.loads("signal x\\nspec safe = always[0, 1] (x < 2)")
    >>> float(doc.robustness("safe", {"x": [0.5, 1.0, 1.5]}, dt=0.5)[0])
    0.5

``stlc.load(path, params=None)`` reads a spec file (and its imports); ``stlc.loads(text, file="<string>",
params=None)`` takes the spec's text (imports then resolve relative to ``file``'s folder, or the current
directory). Both return a :class:`Document`; ``Document.robustness(name, signals, dt, semantics=...,
backend=..., params=...)`` evaluates a spec. docs/language.md lists what each argument accepts.

The import is light (lark and numpy load on first use) so that ``stlc --help`` starts fast.
"""

from .diagnostics import BackendError, Diagnostic, SpecError, StlcError, TraceError
from .document import Document, load, loads
from .semantics import LogSumExp, Semantics, Standard

__version__ = "0.1.0"

__all__ = ["load", "loads", "Document", "Standard", "LogSumExp", "Semantics", "SpecError", "TraceError",
           "BackendError", "StlcError", "Diagnostic", "__version__"]
