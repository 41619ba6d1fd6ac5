"""Thin wrapper: ``python sweeps/bench.py [--quick] [...]`` runs :func:`jaxplan.bench.main`."""

from jaxplan.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
