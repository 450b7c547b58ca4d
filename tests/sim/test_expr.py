"""Parameter expressions: the small arithmetic grammar, and nothing else."""

from __future__ import annotations

import math

import pytest

from sim.expr import ExpressionError, evaluate


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("2 * pi * bpm / 60", 2 * math.pi * 2.0),
        ("m * (2*pi*f)**2", 3.0 * (2 * math.pi * 0.5) ** 2),
        ("-sqrt(16) + cos(0) + sin(0)", -3.0),
        ("1e-3", 1e-3),
    ],
)
def test_allowed(text, value):
    assert evaluate(text, {"bpm": 120.0, "m": 3.0, "f": 0.5}) == pytest.approx(value)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("__import__('os').system('true')", "unsupported"),
        ("m.real", "unsupported"),
        ("(lambda: 1)()", "unsupported"),
        ("m if m else 2", "unsupported"),
        ("nope + 1", "unknown name 'nope'"),
        ("1 / 0", "division by zero"),
        ("sqrt(-1)", "sqrt"),
        ("2 ** 1000", "exponent"),
        ("1 +", "cannot parse"),
        ("'text'", "only numbers"),
        ("x" * 500, "longer"),
    ],
)
def test_refused(text, words):
    with pytest.raises(ExpressionError, match=words):
        evaluate(text, {"m": 1.0})
