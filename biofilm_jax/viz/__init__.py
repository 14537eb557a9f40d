"""Pictures: renders and movies of runs, and the plots of every analysis (matplotlib,
imported lazily)."""

import os as _os
import sys as _sys


def pyplot():
    """matplotlib.pyplot, imported lazily: the Agg backend (files, no screen) unless pyplot
    is already in use (a notebook's inline backend, a GUI) or MPLBACKEND chooses one.
    The one place every plot of the package gets pyplot from."""
    import matplotlib

    if "matplotlib.pyplot" not in _sys.modules and not _os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
