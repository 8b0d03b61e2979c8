"""Property tests of the scenario loader (issue 9): untrusted input only ever raises
ScenarioError, and valid generated scenarios load with their values kept."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from zmpwalk.errors import ScenarioError
from zmpwalk.scenario import load_scenario

SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

KNOWN = ["robot", "duration", "seed", "gait", "planner", "sim", "criteria", "kind", "step_length",
         "n_steps", "disturbances", "body", "force", "start", "terrain", "slope",
         "robot_variation", "sole_length", "record", "enabled", "timestep", "horizon"]  # fmt: skip

keys = st.one_of(st.sampled_from(KNOWN), st.text(min_size=1, max_size=8))
scalars = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=4)),
    max_leaves=12,
)


def _toml_key(k: str) -> str:
    # a JSON string (control characters escaped, the rest as is) is a TOML basic string once
    # DEL, which TOML also wants escaped, is
    return json.dumps(k, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_key(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _load_text(text: str, overrides=()):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_text(text)
        return load_scenario(path, overrides)


@SETTINGS
@given(st.dictionaries(keys, values, max_size=8))
def test_arbitrary_documents_raise_only_scenario_errors(doc):
    text = "\n".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items())
    try:
        _load_text(text)
    except ScenarioError:
        pass


@pytest.mark.filterwarnings("ignore::hypothesis.errors.NonInteractiveExampleWarning")
def test_the_generated_documents_are_toml():
    """The document strategy above mostly writes valid TOML (else it would only test the
    parser's rejection)."""
    import tomllib

    docs = [st.dictionaries(keys, values, max_size=8).example() for _ in range(50)]
    ok = 0
    for doc in docs:
        text = "\n".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in doc.items())
        try:
            tomllib.loads(text)
            ok += 1
        except tomllib.TOMLDecodeError:
            pass
    assert ok >= 40


@SETTINGS
@given(st.text(max_size=200))
def test_arbitrary_text_raises_only_scenario_errors(text):
    try:
        _load_text(text)
    except ScenarioError:
        pass


@SETTINGS
@given(st.lists(st.text(max_size=40), min_size=1, max_size=3))
def test_arbitrary_overrides_raise_only_scenario_errors(overrides):
    try:
        load_scenario("biped_stand", overrides)
    except ScenarioError:
        pass


@SETTINGS
@given(
    duration=st.floats(0.01, 3600.0),
    seed=st.integers(0, 2**32 - 1),
    step=st.floats(-0.6, 0.6),
    n_steps=st.integers(0, 1000),
    horizon=st.floats(0.01, 5.0),
    n_div=st.integers(1, 1000),
    kind=st.sampled_from(["stand", "sway", "walk"]),
)
def test_generated_valid_scenarios_keep_their_values(duration, seed, step, n_steps, horizon,
                                                     n_div, kind):  # fmt: skip
    text = (
        f'robot = "biped"\nduration = {duration!r}\nseed = {seed}\n'
        f'[gait]\nkind = "{kind}"\nstep_length = {step!r}\nn_steps = {n_steps}\n'
        f"[planner]\nhorizon = {horizon!r}\nn_div = {n_div}\n"
    )
    s = _load_text(text)
    assert (s.duration, s.seed, s.gait.kind, s.gait.step_length, s.gait.n_steps) == (
        duration, seed, kind, step, n_steps
    )  # fmt: skip
    assert (s.planner.horizon, s.planner.n_div) == (horizon, n_div)
