"""summary.json writer/reader (demcouple/io/summary.py): strict JSON, null with a reason, atomic write."""
from __future__ import annotations

import json
import math

import pytest

from demcouple.io.summary import (NOT_FINITE, NULL_REASONS, read_summary, read_summary_json, strict_summary,
                                  write_summary_json)


def _strict_loads(text):
    def refuse(name):
        raise ValueError(name)
    return json.loads(text, parse_constant=refuse)


def test_non_finite_numbers_become_null_with_their_reason(tmp_path):
    summary = {"Q_star": 0.1, "z_r": float("nan"), "big": float("inf"), "t_steady": None, "steady": False,
               "nested": {"a": -float("inf"), "b": 2}, "series": [1.0, float("nan")],
               NULL_REASONS: {"z_r": "too few rows", "t_steady": "not steady", "Q_star": "stale reason"}}
    path = tmp_path / "summary.json"
    reasons = write_summary_json(path, summary)
    out = _strict_loads(path.read_text())  # a strict parser (jq, JavaScript) reads it
    assert out["z_r"] is None and out["big"] is None and out["nested"]["a"] is None and out["series"][1] is None
    assert out["Q_star"] == 0.1 and out["nested"]["b"] == 2 and out["steady"] is False
    assert reasons == out[NULL_REASONS] == {"z_r": "too few rows", "big": NOT_FINITE, "t_steady": "not steady",
                                             "nested.a": NOT_FINITE, "series[1]": NOT_FINITE}
    assert not (tmp_path / "summary.json.tmp").exists()
    assert read_summary_json(path) == out
    assert math.isnan(summary["z_r"])  # the caller's dict is left as it was


def test_reader_refuses_nan(tmp_path):
    path = tmp_path / "summary.json"
    path.write_text('{"z_r": NaN}')
    with pytest.raises(ValueError, match="NaN"):
        read_summary_json(path)


def test_strict_summary_of_finite_numbers_has_no_reasons():
    assert strict_summary({"Q_star": 0.2, "n": 3})[NULL_REASONS] == {}


def test_read_summary_gives_nan_for_the_nulls_with_a_reason(tmp_path):
    """The inverse of the writer: a null it wrote for a number that was not finite reads back as NaN (nested and
    in lists too); a null without a reason (an absent value, not a number) stays None."""
    summary = {"Q_star": 0.1, "z_r": float("nan"), "t_steady": None, "label": None,
               "nested": {"a": -float("inf"), "b": 2}, "series": [1.0, float("nan")],
               NULL_REASONS: {"z_r": "too few rows", "t_steady": "not steady"}}
    path = tmp_path / "summary.json"
    written = write_summary_json(path, summary)
    values, reasons = read_summary(path)
    assert reasons == written and values[NULL_REASONS] == written
    assert math.isnan(values["z_r"]) and math.isnan(values["t_steady"]) and values["label"] is None
    assert math.isnan(values["nested"]["a"]) and values["nested"]["b"] == 2
    assert values["series"][0] == 1.0 and math.isnan(values["series"][1]) and values["Q_star"] == 0.1
