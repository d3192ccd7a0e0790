"""Sweeps and populations past one process, on Dask (``pip install 'kick_ros[dist]'``).

:mod:`.spec` reads a SPEC (the grid), :mod:`.store` keeps a sweep folder, :mod:`.runner`
runs the cells on a cluster, :mod:`.population` spreads one run's population, and
:mod:`.cluster` imports and connects to Dask. Only :mod:`.cluster`, :mod:`.runner` and
:mod:`.population` need Dask, and they import it when called.
"""
