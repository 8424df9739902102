"""docs/config.md's reference tables are generated from the dataclasses and must be up to date."""

from __future__ import annotations

import pytest

from cluster.config import reference


def test_committed_config_reference_is_fresh():
    """Fails when a field, default or docstring changed without `python -m cluster.config.reference`."""
    text = reference.DOC.read_text()
    assert reference.render_doc(text) == text, \
        "docs/config.md is stale: run python -m cluster.config.reference"
    assert reference.main(["--check"]) == 0


def test_reference_lists_nested_fields_and_every_algorithm():
    md = reference.reference_markdown()
    for key in ("`exploration.polyrl.bond_length`", "`exploration.ou.dt`", "`algo.policy_net.hidden_sizes`",
                "`algo.actor_net.hidden_sizes`", "`train.seed`", "`transfer.freeze`",
                "#### algo (name: ddpg)"):
        assert key in md
    assert "RENAMED_KEYS" not in md  # a ClassVar is not a field


def test_render_doc_needs_the_markers():
    with pytest.raises(ValueError, match="marker lines"):
        reference.render_doc("no markers here")
    stale = f"intro\n{reference.BEGIN}\nold table\n{reference.END}\noutro\n"
    fresh = reference.render_doc(stale)
    assert fresh.startswith("intro\n") and fresh.endswith(f"{reference.END}\noutro\n")
    assert "old table" not in fresh
    assert reference.render_doc(fresh) == fresh
