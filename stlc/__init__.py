"""stlc: a Signal Temporal Logic specification language and compiler toolkit for robot planning.

    >>> import stlc
    >>> doc = stlc.loads("signal x\\nspec safe = always[0, 1] (x < 2)")
    >>> float(doc.robustness("safe", {"x": [0.5, 1.0, 1.5]}, dt=0.5)[0])
    0.5

The import is light (lark and numpy load on first use) so that ``stlc --help`` starts fast.
"""

from .diagnostics import BackendError, Diagnostic, SpecError, StlcError, TraceError
from .document import Document, load, loads
from .semantics import LogSumExp, Semantics, Standard

__version__ = "0.1.0"

__all__ = ["load", "loads", "Document", "Standard", "LogSumExp", "Semantics", "SpecError", "TraceError",
           "BackendError", "StlcError", "Diagnostic", "__version__"]
