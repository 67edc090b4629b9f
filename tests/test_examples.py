"""The shipped example configs must build with today's keys, so `explab train <file>` works."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from explab.config import build_config

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
YAML_FILES = sorted(EXAMPLES.glob("*.yaml"))


def test_examples_ship_a_config_and_list_each_one() -> None:
    assert YAML_FILES, f"no example configs in {EXAMPLES}"
    readme = (EXAMPLES / "README.md").read_text()
    for path in YAML_FILES:
        assert f"`{path.name}`" in readme, f"{path.name} is not described in examples/README.md"


@pytest.mark.parametrize("path", YAML_FILES, ids=[p.name for p in YAML_FILES])
def test_example_config_builds(path: Path) -> None:
    cfg = build_config(file=path)
    assert cfg.name == path.stem  # runs land in runs/<file's name>/
    # an override still wins over the file, as the README shows
    assert build_config(file=path, overrides=["seed=7"]).seed == 7


def test_multiroom_rnd_is_ppo_plus_rnd_on_multiroom() -> None:
    cfg = build_config(file=EXAMPLES / "multiroom-rnd.yaml")
    assert cfg.env.id == "minigrid:MiniGrid-MultiRoom-N4-S5-v1"
    assert cfg.intrinsic.method == "rnd" and cfg.intrinsic.int_coef > 0


def test_readme_snippets_build(tmp_path: Path) -> None:
    readme = (EXAMPLES / "README.md").read_text()
    snippets = re.findall(r"```yaml\n(.*?)```", readme, re.DOTALL)
    assert snippets
    for i, text in enumerate(snippets):
        path = tmp_path / f"snippet_{i}.yaml"
        path.write_text(text)
        build_config(file=path)
