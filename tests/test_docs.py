"""The README and docs/ stay true: the quickstart runs, and every relative link points at a file.

The quickstart test takes the one ```bash block under the README's ``## Quickstart`` heading and runs
each command in a fresh folder holding a copy of ``configs/``, as a reader would from the repository
root. ``climb train`` lines get ``--set`` overrides appended that shrink the run to a few hundred env
steps on one worker with one env and tiny networks (``train.total_steps`` is divided by
:data:`BUDGET_DIVISOR`, so a resume that raises it still raises it). ``tensorboard`` lines start a
server, so they are not run: the test checks that ``tensorboard`` is importable instead.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"

#: ``train.total_steps`` of a quickstart line is divided by this (65536 -> 256 env steps).
BUDGET_DIVISOR = 256
#: Env steps per iteration of the shrunk runs (one worker x one env).
TINY_ITERATION = 128
#: Seconds one quickstart command may take.
COMMAND_TIMEOUT_S = 150


# --------------------------------------------------------------------------------------------------
# Markdown helpers
# --------------------------------------------------------------------------------------------------

_FENCE = re.compile(r"^(```|~~~)")


def section_code_blocks(text: str, heading: str) -> list[tuple[str, str]]:
    """``(info string, body)`` of every fenced block between ``heading`` and the next heading of the
    same or a higher level."""
    level = len(heading) - len(heading.lstrip("#"))
    lines = text.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == heading)
    except StopIteration:
        raise AssertionError(f"README.md has no heading {heading!r}") from None
    blocks, fence, info, body = [], None, "", []
    for line in lines[start + 1:]:
        if fence is None:
            m = re.match(r"^(#+)\s", line)
            if m and len(m.group(1)) <= level:
                break
            if _FENCE.match(line):
                fence, info, body = line[:3], line[3:].strip(), []
        elif line.startswith(fence):
            blocks.append((info, "\n".join(body)))
            fence = None
        else:
            body.append(line)
    return blocks


def quickstart_commands() -> list[list[str]]:
    """The commands of the README's quickstart block, each split like a shell would (comments dropped)."""
    text = README.read_text(encoding="utf-8")
    blocks = section_code_blocks(text, "## Quickstart")
    assert len(blocks) == 1 and blocks[0][0] == "bash", (
        f"## Quickstart must hold exactly one ```bash block, found {[info for info, _ in blocks]}")
    # a trailing backslash continues the command on the next line, as in a shell
    joined = re.sub(r"\\\n", " ", blocks[0][1])
    return [argv for line in joined.splitlines() if (argv := shlex.split(line, comments=True))]


def _strip_code(text: str) -> str:
    """Markdown without fenced blocks and inline code spans (links there are not links)."""
    out, fence = [], None
    for line in text.splitlines():
        if fence is None and _FENCE.match(line):
            fence = line[:3]
            continue
        if fence is not None:
            if line.startswith(fence):
                fence = None
            continue
        out.append(re.sub(r"`[^`]*`", "", line))
    return "\n".join(out)


_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def markdown_links(text: str) -> list[str]:
    """Targets of the inline links and images of a markdown text, code excluded."""
    return _LINK.findall(_strip_code(text))


def github_anchors(text: str) -> set[str]:
    """Anchors GitHub makes for a markdown file: heading slugs (numbered when repeated) and ``<a id>``s."""
    anchors: set[str] = set(re.findall(r"<a\s+(?:id|name)=\"([^\"]+)\"", text))
    seen: dict[str, int] = {}
    for line in _strip_code_blocks_only(text).splitlines():
        m = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _strip_code_blocks_only(text: str) -> str:
    out, fence = [], None
    for line in text.splitlines():
        if fence is None and _FENCE.match(line):
            fence = line[:3]
        elif fence is not None and line.startswith(fence):
            fence = None
        elif fence is None:
            out.append(line)
    return "\n".join(out)


def doc_files() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


# --------------------------------------------------------------------------------------------------
# Links
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("path", doc_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_at_existing_files(path: Path):
    broken = []
    for target in markdown_links(path.read_text(encoding="utf-8")):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):  # http:, https:, mailto:, ...
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / file_part).resolve() if file_part else path
        if not dest.exists():
            broken.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in github_anchors(dest.read_text("utf-8")):
            broken.append(f"{target} (no heading with anchor #{anchor} in {dest.relative_to(ROOT)})")
    assert not broken, f"{path.relative_to(ROOT)}: broken links: {broken}"


def test_the_manual_pages_exist_and_the_readme_links_them():
    def targets(path: Path) -> set[str]:
        return {t.partition("#")[0] for t in markdown_links(path.read_text(encoding="utf-8"))}

    readme_targets, index_targets = targets(README), targets(DOCS / "README.md")
    for page in sorted(DOCS.glob("*.md")):
        if page.name != "README.md":
            assert page.name in index_targets, f"docs/README.md does not link {page.name}"
    assert "docs/README.md" in readme_targets


def test_config_reference_has_its_generator_markers_in_order():
    lines = (DOCS / "config.md").read_text(encoding="utf-8").splitlines()
    begin = "<!-- BEGIN GENERATED: python -m cluster.config.reference -->"
    end = "<!-- END GENERATED -->"
    assert lines.count(begin) == 1 and lines.count(end) == 1
    assert lines.index(begin) < lines.index(end)


# --------------------------------------------------------------------------------------------------
# The quickstart
# --------------------------------------------------------------------------------------------------


def _config_algo(config_path: Path) -> str:
    data = yaml.safe_load(config_path.read_text(encoding="utf-8")) or {}
    return str((data.get("algo") or {}).get("name", "trpo"))


def shrink_train(argv: list[str], workdir: Path) -> list[str]:
    """``climb train ...`` with overrides appended that make it a run of a few hundred env steps."""
    sets = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--set"]
    total = next((int(float(s.split("=", 1)[1])) for s in sets if s.startswith("train.total_steps=")), None)
    tiny_total = max(TINY_ITERATION, (total // BUDGET_DIVISOR) if total else 2 * TINY_ITERATION)
    config = next(a for a in argv[2:] if not a.startswith("-") and a.endswith((".yaml", ".yml")))
    algo = _config_algo(workdir / config)
    overrides = [
        f"train.total_steps={tiny_total}",
        f"train.steps_per_iteration={TINY_ITERATION}",
        "workers.num_workers=1",
        "workers.envs_per_worker=1",
        "env.max_episode_steps=50",
        "logging.eval_every=0",
        "logging.video_every=0",
    ]
    if algo == "trpo":
        overrides += ["algo.policy_net.hidden_sizes=[8]", "algo.value_net.hidden_sizes=[8]",
                      "algo.value_epochs=1"]
    elif algo == "ddpg":
        overrides += ["algo.actor_net.hidden_sizes=[8]", "algo.critic_net.hidden_sizes=[8]",
                      "algo.batch_size=32", "algo.learning_starts=0", "train.chunk_steps=16"]
    out = list(argv)
    for item in overrides:
        out += ["--set", item]
    return [*out, "--no-progress"]


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_quickstart_runs(tmp_path: Path):
    commands = quickstart_commands()
    programs = {argv[0] for argv in commands}
    assert programs <= {"climb", "tensorboard"}, f"the quickstart runs programs the test cannot: {programs}"
    assert any(argv[:2] == ["climb", "train"] for argv in commands)

    climb = Path(sys.executable).parent / "climb"
    assert climb.is_file(), f"no climb console script next to {sys.executable}; install the package"
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # never join someone's cluster
    env.setdefault("MUJOCO_GL", "egl")
    env["RAY_USAGE_STATS_ENABLED"] = "0"

    for argv in commands:
        if argv[0] == "tensorboard":
            assert importlib.util.find_spec("tensorboard") is not None, "tensorboard is not installed"
            continue
        if argv[1:2] == ["train"]:
            argv = shrink_train(argv, tmp_path)
        result = subprocess.run([str(climb), *argv[1:]], cwd=tmp_path, env=env, capture_output=True,
                                text=True, timeout=COMMAND_TIMEOUT_S)
        assert result.returncode == 0, (
            f"{shlex.join(argv)} exited with {result.returncode}\n--- stdout\n{result.stdout[-4000:]}"
            f"\n--- stderr\n{result.stderr[-4000:]}")

    if any("--resume" in argv for argv in commands):
        # the resume continued the first run's folder (and wrote its own checkpoint) instead of a new one
        run_dirs = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
        assert len(run_dirs) == 1, run_dirs
        assert len(list((run_dirs[0] / "checkpoints").glob("ckpt_*.pt"))) >= 2
