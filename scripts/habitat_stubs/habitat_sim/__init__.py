"""Import-only stand-in for habitat-sim's `habitat_sim`.

habitat-sim is not on PyPI; habitat-lab imports it at package import time, but its dataset and
episode classes (the only part zson's tests use) never call it.
"""

from _stand_in import stand_in

stand_in(__name__, "logging", "nav", "physics", "sensor", "sim", "simulator", "utils.common")
