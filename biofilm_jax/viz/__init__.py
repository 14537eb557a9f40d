"""Pictures: renders and movies of runs, and the plots of every analysis (matplotlib,
imported lazily)."""
