import numpy as np

from adapters.core.camera import CameraModel, Intrinsics
from adapters.core.values import Observation


def _obs(bin_region=None, h=48, w=64):
    cam = CameraModel(Intrinsics.d435().scaled(w, h))
    return Observation(rgb=np.zeros((h, w, 3), np.uint8), depth=None, camera=cam, bin_region=bin_region)


def test_search_region_is_the_bin_region_when_known():
    assert _obs(bin_region=(3, 4, 50, 40)).search_region == (3, 4, 50, 40)


def test_search_region_falls_back_to_the_whole_frame():
    assert _obs().search_region == (0, 0, 64, 48)
