"""docs/verbs.md stays in step with the registry: every verb, parameter and picture."""

from __future__ import annotations

import re
from pathlib import Path

from sim.verbs import REGISTRY
from sim.verbs.quality import WORDS

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_every_verb_parameter_quality_and_picture_is_documented():
    text = (DOCS / "verbs.md").read_text()
    for name, verb in REGISTRY.items():
        match = re.search(rf"^## {re.escape(name)} \({re.escape(verb.section)}\)$", text, re.M)
        assert match, f"no section for {name}"
        section = text[match.end() :].split("\n## ", 1)[0]
        for p in verb.params:
            assert f"`{p.name}`" in section, (name, p.name)
        assert "**Tests.**" in section and "![" in section, name
    for word in WORDS:
        assert f"`{word}`" in text, word
    for image in re.findall(r"\]\((img/[^)]+)\)", text):
        assert (DOCS / image).is_file(), image
