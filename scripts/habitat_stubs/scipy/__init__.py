"""Import-only stand-in for `scipy`, used only where the real one is not installed.

habitat-lab needs habitat-sim, which is not on PyPI, so it runs here on stand-ins; it also imports
scipy (35 MB) at package import time for simulator utilities and map drawing, which the dataset
and episode classes never call.
"""

from _stand_in import stand_in

stand_in(__name__, "ndimage")
