"""Mechanics of one impact and its statistics (imports neither ``acoustics`` nor ``dsmc``)."""

from model._numba_stamp import refresh_cache as _refresh_cache

_refresh_cache(__file__)  # numba's cache misses changes of a kernel's callees (see there)
