"""The experiments, demo and benchmark harness around jaxplan (not part of the library).

``jaxplan demo``, ``jaxplan figures`` and ``jaxplan bench`` run these modules: the paper's
experiments on the built-in scenario (:mod:`jaxplan_experiments.demo`,
:mod:`jaxplan_experiments.demo_hybrid`), the figure regeneration
(:mod:`jaxplan_experiments.figures`) and the benchmarks against peer planners
(:mod:`jaxplan_experiments.bench`). They import :mod:`jaxplan`; the library never imports
them (the CLI reaches them by module name only).
"""
