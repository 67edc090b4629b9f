"""Combined bonuses: a product and a weighted sum of registered methods' bonuses, each term
built from its own section; masks, warm-up and episodes from the terms; an exact resume and
the section's errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from helpers import assert_bonus_resumes_exactly, assert_one_line_config_error, random_transitions

from explab.config import build_config
from explab.intrinsic import make_intrinsic
from explab.intrinsic.base import Bonus
from explab.intrinsic.combine import Combine

VEC = gym.spaces.Box(-10.0, 10.0, (4,), np.float32)
ACT = gym.spaces.Discrete(3)
SMALL = ("intrinsic.rnd.hidden=[16]", "intrinsic.rnd.embed_dim=8", "env.num_envs=3")


def _made(method: str, *extra: str, seed: int = 0):
    cfg = build_config(overrides=[f"intrinsic.method={method}", *SMALL, *extra])
    torch.manual_seed(seed)
    return make_intrinsic(method, VEC, ACT, 3, cfg.intrinsic)


@pytest.mark.parametrize("op", ["product", "sum"])
def test_the_combination_is_the_terms_product_or_weighted_scaled_sum(op):
    extra = ("intrinsic.combine.op=sum", "intrinsic.combine.weights=[2,0.5]") if op == "sum" else ()
    combo = _made("combine", *extra)
    assert isinstance(combo, Combine) and [p.name for p in combo.parts] == ["rnd", "counts"]
    torch.manual_seed(0)  # the terms alone, built as the combination built them
    rnd = _made("rnd")
    torch.manual_seed(0)
    rnd.load_state_dict(combo.parts[0].state_dict())
    counts = _made("counts")
    counts.load_state_dict(combo.parts[1].state_dict())
    for batch in random_transitions(2, 6, 3, 4, seed=1):
        got = combo.compute(batch)
        b_rnd, b_counts = rnd.compute(batch), counts.compute(batch)
        if op == "product":
            torch.testing.assert_close(got.values, b_rnd * b_counts)
        else:
            s_rnd, s_counts = (float(s.std) for s in combo.scales)
            torch.testing.assert_close(got.values, 2 * b_rnd / s_rnd + 0.5 * b_counts / s_counts)
        assert got.valid is None


def test_a_step_is_valid_where_every_term_is_and_the_terms_declarations_carry():
    combo = _made("combine")
    mask = torch.tensor([[1.0, 0.0], [1.0, 1.0]])
    out = combo._combine([Bonus(torch.ones(2, 2), mask), Bonus(torch.full((2, 2), 3.0))])
    assert torch.equal(out.valid, mask) and torch.equal(out.values, torch.full((2, 2), 3.0))
    assert combo.needs_warmup and not combo.warmup_counts  # RND's normaliser
    assert combo.episodic  # counts' episodic term
    assert not _made("combine", "intrinsic.combine.terms=[rnd,icm]").episodic
    before = combo.parts[0].obs_rms.count
    combo.warmup_rollout(torch.randn(5, 3, 4), torch.zeros(5, 3))
    assert combo.parts[0].obs_rms.count == before + 15


def test_a_resume_gives_the_same_bonuses():
    batches = random_transitions(4, 8, 3, 4, seed=2)
    assert_bonus_resumes_exactly(lambda seed: _made("combine", "intrinsic.combine.op=sum", seed=seed), batches, 2)


@pytest.mark.parametrize(("override", "needle"), [
    ("intrinsic.combine.terms=[rnd]", "'intrinsic.combine.terms' needs at least two"),
    ("intrinsic.combine.terms=[rnd,cunts]", "'intrinsic.combine.terms': unknown intrinsic method 'cunts'. Did you mean 'counts'?"),
    ("intrinsic.combine.terms=[rnd,combine]", "cannot hold combine"),
    ("intrinsic.combine.weights=[1,2]", "is for intrinsic.combine.op=sum"),
    ("intrinsic.rnd.epochs=0", "'intrinsic.rnd.epochs' must be positive"),  # a term's section is checked
])
def test_bad_settings_are_one_clear_error(override, needle):
    assert_one_line_config_error("combine", override, needle)
