"""The search backends the tests run on: ``jax`` always, ``native`` when its library is built
(skipped with the reason otherwise; ``make test`` builds it first)."""

from __future__ import annotations

import pytest

from jaxplan.native import availability

NATIVE_OK, NATIVE_WHY = availability()
#: skip mark for tests of the native kernel
needs_native = pytest.mark.skipif(not NATIVE_OK, reason=f"native A* kernel not built: {NATIVE_WHY}")
#: ``@pytest.mark.parametrize("backend", BACKENDS)``
BACKENDS = ("jax", pytest.param("native", marks=needs_native))
