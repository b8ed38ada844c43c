"""Curve model: raw data read-only, derived columns beside them, metadata frozen."""

import dataclasses

import numpy as np
import pytest

from pipeline.curve import Curve, CurveMetadata
from pipeline.errors import CurveDataError
from synthcurves import make_curve


def test_raw_arrays_are_read_only_copies():
    h = np.linspace(1, 0, 20)
    v = np.zeros(20)
    c = Curve(raw={"height_m": h, "deflection_V": v}, metadata=CurveMetadata("x"))
    h[0] = 99.0  # the caller's array: the curve holds a copy
    assert c["height_m"][0] == 1.0
    with pytest.raises(ValueError):
        c.raw["height_m"][0] = 5.0
    with pytest.raises(TypeError):
        c.raw["new"] = v  # mapping proxy
    assert c["segment_file"].tolist() == [0] * 20


def test_with_derived_returns_new_curve_and_keeps_old():
    c, _ = make_curve(n=50)
    c2 = c.with_derived({"stage": "x"}, extra=np.ones(c.n_points))
    assert "extra" in c2 and "extra" not in c
    assert c2.history == ({"stage": "x"},) and c.history == ()
    assert c2.raw["height_m"] is c.raw["height_m"]
    with pytest.raises(ValueError):
        c2["extra"][0] = 2.0


def test_metadata_is_frozen():
    md = CurveMetadata("f", spring_constant_N_per_m=0.1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        md.spring_constant_N_per_m = 1.0
    assert md.replace(spring_constant_N_per_m=0.2).spring_constant_N_per_m == 0.2
    assert CurveMetadata.from_dict(md.to_dict()) == md


def test_inconsistent_columns_raise():
    with pytest.raises(CurveDataError):
        Curve(raw={"height_m": np.zeros(3), "deflection_V": np.zeros(4)}, metadata=CurveMetadata("x"))
    with pytest.raises(CurveDataError):
        Curve(raw={"height_m": np.zeros(3)}, metadata=CurveMetadata("x"))
    with pytest.raises(CurveDataError):
        Curve(raw={"height_m": np.zeros(3), "force_N": np.zeros(3), "deflection_V": np.zeros(3)},
              metadata=CurveMetadata("x"))
