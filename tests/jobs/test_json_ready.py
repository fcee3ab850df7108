"""A result made JSON-ready: numpy arrays and scalars as Python values, NaN and infinities as null, the same
output as converting element by element."""
import json
import math

import numpy as np

from jobs.runners import to_json_ready


def _elementwise(obj):
    """The reference: every array to lists first, then each value on its own."""
    if isinstance(obj, dict):
        return {k: _elementwise(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_elementwise(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _elementwise(obj.tolist())
    if isinstance(obj, np.generic):
        return _elementwise(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def test_arrays_scalars_and_non_finite_values():
    rng = np.random.default_rng(0)
    with_gaps = rng.standard_normal((4, 3))
    with_gaps[1, 2], with_gaps[3, 0] = np.nan, -np.inf
    result = {"a": np.array([1.0, np.nan, np.inf]), "b": [np.float64(2.0), float("nan"), 3, "x", None],
              "c": np.arange(3), "d": with_gaps, "e": np.float32(0.5), "f": np.array([True, False]),
              "g": (np.int64(7), np.array([], dtype=float)), "h": {"nested": [rng.standard_normal(5)]},
              "i": np.array([1 + 2j])}
    ready = to_json_ready(result)
    assert ready == _elementwise(result)
    assert ready["a"] == [1.0, None, None] and ready["d"][1][2] is None and ready["d"][3][0] is None
    assert ready["c"] == [0, 1, 2] and type(ready["c"][0]) is int and ready["f"] == [True, False]
    assert type(ready["d"][0][0]) is float and type(ready["e"]) is float
    del ready["i"]                                     # complex values are not JSON; the rest serializes
    assert json.loads(json.dumps(ready, allow_nan=False))["b"] == [2.0, None, 3, "x", None]
