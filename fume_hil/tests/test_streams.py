import json
import math

from fume_hil.streams import Sample


def test_json_lines_are_standard_json_with_null_for_what_is_not_finite():
    extra = {"ci95": (9000.0, math.inf), "t_ref": 0.5, "x": [math.nan]}
    text = Sample("mass_kg", math.nan, 1.0, 2.0, 3, extra).to_json()
    assert "NaN" not in text and "Infinity" not in text
    body = json.loads(text)
    assert body["value"] is None and body["ci95"] == [9000.0, None] and body["x"] == [None]
    back = Sample.from_json(text)
    assert math.isnan(back.value) and back.extra["ci95"] == [9000.0, math.inf] and back.extra["t_ref"] == 0.5
