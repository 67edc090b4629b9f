"""Algorithm-agnostic building blocks: rollout storage, advantages, normalisers, the optimiser, seeding."""
