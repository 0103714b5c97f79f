"""``AsyncClient`` has the calls of ``Client`` and ``AsyncJob`` those of ``Job``, with the same
parameters (the README says "same calls"); ``close`` is ``aclose`` in the async twin."""

from __future__ import annotations

import inspect
import warnings

import pytest

from forcegrasp.client import AsyncClient, Client
from forcegrasp.client.sdk import AsyncJob, Job, _timeout_s

ASYNC_NAME = {"close": "aclose"}


def _public(cls: type) -> dict[str, object]:
    return {k: v for k, v in inspect.getmembers(cls) if not k.startswith("_")}


@pytest.mark.parametrize(("sync", "asyn"), [(Client, AsyncClient), (Job, AsyncJob)])
def test_the_async_twin_has_the_same_public_calls(sync: type, asyn: type) -> None:
    s, a = _public(sync), _public(asyn)
    assert {ASYNC_NAME.get(k, k) for k in s} == set(a)
    for name, member in s.items():
        twin = a[ASYNC_NAME.get(name, name)]
        if isinstance(member, property):
            assert isinstance(twin, property), name
            continue
        assert inspect.iscoroutinefunction(twin), f"{asyn.__name__}.{name} is not async"
        ps = list(inspect.signature(member).parameters)  # type: ignore[arg-type]
        pa = list(inspect.signature(twin).parameters)  # type: ignore[arg-type]
        assert ps == pa, (name, ps, pa)


def test_wait_takes_timeout_s_and_the_old_timeout_with_a_warning() -> None:
    assert "timeout_s" in inspect.signature(Job.wait).parameters
    assert _timeout_s(5.0, None) == 5.0
    with pytest.warns(DeprecationWarning, match="timeout_s"):
        assert _timeout_s(None, 7.0) == 7.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _timeout_s(None, None) is None
