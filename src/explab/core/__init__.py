"""Algorithm-agnostic building blocks: rollout storage, advantages, normalisers, seeding."""
