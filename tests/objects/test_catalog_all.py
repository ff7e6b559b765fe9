"""Every catalogued object rests as its frame says (minutes: all 78 meshes' stable poses), in the
slow tier; out of test_catalog.py, whose module-wide smoke mark would put it in the smoke tier."""

import pytest

from tests.objects.test_catalog import _nearest_rest_tilt_deg


@pytest.mark.slow
def test_every_catalogued_object_rests_as_its_frame_says(catalog):
    tilted = {i: t for i in catalog.ids if (t := _nearest_rest_tilt_deg(catalog.get(i).load_mesh())) >= 20.0}
    assert not tilted
