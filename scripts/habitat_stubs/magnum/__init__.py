"""Import-only stand-in for `magnum` (Magnum's Python bindings, shipped inside habitat-sim).

habitat-sim is not on PyPI; habitat-lab imports magnum at package import time, but its dataset
and episode classes never call it.
"""

from _stand_in import stand_in

stand_in(__name__)
