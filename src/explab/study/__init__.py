"""A study as data, below both the pages that report it (:mod:`explab.analysis`) and the
sweep that runs it (:mod:`explab.experiments.sweep`): the model and registry
(:mod:`~explab.study.model`), where its runs stand (:mod:`~explab.study.status`,
:mod:`~explab.study.progress`) and their archive (:mod:`~explab.study.archive`)."""
