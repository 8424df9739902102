"""The shipped experiments: names, the path-or-name rule of ``climb train``, ``climb configs``."""

from __future__ import annotations

from pathlib import Path

import pytest

from cluster import __version__
from cluster.commands import cli
from cluster.config import shipped
from cluster.config.loader import load_config
from cluster.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


def test_every_file_of_configs_is_a_shipped_experiment_that_loads():
    files = sorted(p.stem for p in (REPO / "configs").glob("*.yaml"))
    assert shipped.names() == files and "default" in files
    assert (REPO / "configs").resolve() == shipped.CONFIG_DIR
    for name in files:
        assert load_config(name).name, name
        assert shipped.describe(name), f"{name}.yaml: no header comment to describe it"


def test_a_name_with_or_without_suffix_reads_the_shipped_file():
    assert shipped.resolve("default") == shipped.CONFIG_DIR / "default.yaml"
    assert shipped.resolve("default.yaml") == shipped.CONFIG_DIR / "default.yaml"
    assert load_config("default") == load_config(REPO / "configs" / "default.yaml")


def test_an_existing_path_wins_over_a_shipped_name(tmp_path, monkeypatch):
    mine = tmp_path / "default"
    mine.write_text((shipped.CONFIG_DIR / "hopper_trpo.yaml").read_text())
    monkeypatch.chdir(tmp_path)
    assert shipped.resolve("default") == Path("default")
    assert load_config("default").name == load_config("hopper_trpo").name != load_config(
        shipped.CONFIG_DIR / "default.yaml").name


@pytest.mark.parametrize("name", ["nope", "configs/nope.yaml", "../default", ""])
def test_an_unknown_name_lists_the_shipped_ones(name):
    with pytest.raises(ConfigError, match="does not exist.*climb configs.*default"):
        shipped.resolve(name)
    with pytest.raises(ConfigError, match="is not a shipped experiment; they are: .*default"):
        shipped.path_of(name)


def test_climb_configs_lists_and_shows(capsys):
    assert cli.main(["configs"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listed[: len(shipped.names())]] == shipped.names()
    assert cli.main(["configs", "show", "hopper_ddpg"]) == 0
    assert capsys.readouterr().out == (shipped.CONFIG_DIR / "hopper_ddpg.yaml").read_text()
    assert cli.main(["configs", "show", "nope"]) == 2
    assert "is not a shipped experiment" in capsys.readouterr().err
    assert cli.main(["configs", "show"]) == 2
    assert cli.main(["configs", "list", "default"]) == 2
    assert "climb configs show default" in capsys.readouterr().err


def test_climb_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"climb-rl {__version__}"
