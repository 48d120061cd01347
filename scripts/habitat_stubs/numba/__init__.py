"""Import-only stand-in for `numba`, used only where the real one is not installed.

habitat-lab needs habitat-sim, which is not on PyPI, so it runs here on stand-ins; it also imports
numba (with llvmlite, 60 MB) at package import time to decorate a seeding helper and map drawing,
which the dataset and episode classes never call. The decorators return the function unchanged.
"""


def njit(*args, **kwargs):
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda f: f


jit = njit
