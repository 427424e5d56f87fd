"""JSON helpers (:mod:`ofsmc._json`): NumPy values made plain, and "no limit" (inf) surviving a
round trip through a file as the string the files use."""

from __future__ import annotations

import json
import math

import numpy as np

from ofsmc._json import as_floats, json_plain, json_safe


def test_json_plain_round_trips_numpy_and_non_finite_values() -> None:
    value = {"a": np.float64(1.5), "b": np.int64(3), "c": np.array([1.0, np.inf, -np.inf]),
             "d": (np.bool_(True), math.nan), "e": [np.float32(0.25)]}
    text = json.dumps(json_plain(value), allow_nan=False)  # strict JSON
    back = json.loads(text)
    assert back["a"] == 1.5 and back["b"] == 3 and back["d"][0] is True
    np.testing.assert_array_equal(as_floats(back["c"]), [1.0, np.inf, -np.inf])
    assert math.isnan(float(back["d"][1])) and back["e"] == [0.25]


def test_json_safe_writes_null_and_old_files_read_null_as_missing() -> None:
    assert json_safe({"x": [np.float64(np.inf), 2]}) == {"x": [None, 2]}
    np.testing.assert_array_equal(as_floats([None, "inf", 3]), [np.inf, np.inf, 3.0])
    np.testing.assert_array_equal(as_floats([None], missing=0.0), [0.0])
