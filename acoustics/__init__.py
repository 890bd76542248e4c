"""Recordings of bouncing balls: read, detect impacts, synthesise, measure."""

from model._numba_stamp import refresh_cache as _refresh_cache

_refresh_cache(__file__, "model")  # numba's cache misses changes of a kernel's callees (see there)
