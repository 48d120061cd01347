"""Import-only stand-in for OpenCV's `cv2`, used only where the real one is not installed.

habitat-lab needs habitat-sim, which is not on PyPI, so it runs here on stand-ins; it also imports
cv2 (a 60 MB wheel) at package import time for its map drawing, which the dataset and episode
classes never call. Import-time colour tables call applyColorMap, so it returns zeros.
"""

import numpy as np

from _stand_in import stand_in

stand_in(__name__)

COLORMAP_JET = 2


def applyColorMap(src, colormap):
    return np.zeros((np.asarray(src).size, 1, 3), np.uint8)
