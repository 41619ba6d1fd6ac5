"""Thin wrapper: ``python sweeps/bench.py [--quick] [...]`` runs :func:`jaxplan_experiments.bench.main`."""

from jaxplan_experiments.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
