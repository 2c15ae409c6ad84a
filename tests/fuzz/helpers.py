"""How deep the fuzz suites go: a bounded run in `make test`, a long one behind `-m fuzz_long`.

Each fuzz test is parametrised over FUZZ_DEPTHS and runs its hypothesis property through
`fuzz(prop, examples)`. The short run is derandomised (the same examples every run: no flaky
CI) and keeps no example database (nothing lands in the work tree); the long run draws fresh
examples each time. `deadline=None`: a slow example on a loaded machine is not a failure.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

SHORT_EXAMPLES = 200
LONG_EXAMPLES = 5000

FUZZ_DEPTHS = [
    pytest.param(SHORT_EXAMPLES, id="short"),
    pytest.param(LONG_EXAMPLES, id="long", marks=pytest.mark.fuzz_long),
]


def fuzz(prop: Callable[..., Any], examples: int, *, scale: float = 1.0) -> None:
    """Run the @given property `prop` on `examples` (times `scale`) examples."""
    n = max(1, round(examples * scale))
    short = examples <= SHORT_EXAMPLES
    settings(max_examples=n, deadline=None, database=None, derandomize=short,
             suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])(prop)()
