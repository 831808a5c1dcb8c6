"""The supervisor's API fuzzed from its own OpenAPI document (schemathesis), against the real session.

A real ``Session`` (simulated HSR, the embedded planner, a DMP library) is served by uvicorn on a free
loopback port. Schemathesis reads ``/openapi.json`` over HTTP and sends valid and invalid requests to
every route with the token. Not one may answer 5xx, none may echo more than 1 kB of what was sent, and
afterwards the session still answers and takes a command.
"""

from __future__ import annotations

import contextlib
import json
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is not installed (pip install -e .[dev])")
import requests  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis import GenerationMode  # noqa: E402

from conftest import uvicorn_thread  # noqa: E402
from llmhrc.runtime.session import Session  # noqa: E402
from llmhrc.runtime.setup import SessionConfig  # noqa: E402
from llmhrc.ui import create_app  # noqa: E402

TOKEN = "fuzz-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
EXAMPLES = 1000  # requests generated over every route; negative ones also drop the token, to test the gate
MAX_ECHO = 1024


@contextlib.contextmanager
def _served(root: Path) -> Iterator[tuple[str, Session]]:
    config = SessionConfig(
        task="warm_up_apple",
        seed=0,
        detector="truth",
        library=root / "library.sqlite",
        runs_dir=root / "runs",
        realtime=0.0,
        demonstrator="browser",
    )
    session = Session(config)
    try:
        with uvicorn_thread(create_app(session, TOKEN), log_level="critical") as url:
            yield url, session
            session.estop()
    finally:
        session.close()


def _long_strings(value: Any, found: list[str]) -> list[str]:
    """Every string over MAX_ECHO characters inside ``value`` (a request's body, query or path)."""
    if isinstance(value, str):
        if len(value) > MAX_ECHO:
            found.append(value)
    elif isinstance(value, dict):
        for k, v in value.items():
            _long_strings(k, found)
            _long_strings(v, found)
    elif isinstance(value, list | tuple):
        for v in value:
            _long_strings(v, found)
    return found


def test_fuzzing_every_route_gives_no_5xx_no_echo_and_the_session_still_answers(tmp_path):
    with _served(tmp_path) as (url, session):
        schema = schemathesis.openapi.from_url(f"{url}/openapi.json")
        statuses: Counter[int] = Counter()
        routes: Counter[str] = Counter()  # requests that carried the token, by route
        without_token: Counter[int] = Counter()
        problems: list[str] = []

        @given(case=schema.as_strategy(generation_mode=GenerationMode.POSITIVE) | schema.as_strategy(
            generation_mode=GenerationMode.NEGATIVE))  # fmt: skip
        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            database=None,
            derandomize=True,
            suppress_health_check=list(HealthCheck),
        )
        def send(case: Any) -> None:
            try:
                response = case.call(base_url=url, headers=AUTH, timeout=30)
            except requests.RequestException as e:  # a request the client itself could not send
                problems.append(f"{case.method} {case.formatted_path}: {type(e).__name__}")
                return
            if response.request.headers.get("Authorization") != AUTH["Authorization"]:
                without_token[response.status_code] += 1  # schemathesis left the token out or changed it
                return
            routes[f"{case.method} {case.path}"] += 1
            statuses[response.status_code] += 1
            if response.status_code >= 500:
                problems.append(
                    f"{case.method} {case.formatted_path} -> {response.status_code}: {response.content[:200]!r}"
                )
            sent = _long_strings([case.body, case.query, case.path_parameters], [])
            text = response.content.decode("utf-8", "replace")  # images come back too
            for value in sent:
                if value[: MAX_ECHO + 1] in text or json.dumps(value)[1 : MAX_ECHO + 2] in text:
                    problems.append(f"{case.method} {case.formatted_path} echoed {len(value)} characters")

        send()
        print(f"with the token: {sum(routes.values())} requests over {len(routes)} routes, statuses {dict(statuses)}; "
              f"without it: {dict(without_token)}")  # fmt: skip
        assert not problems, problems[:10]
        assert sum(routes.values()) >= 500, routes
        spec = requests.get(f"{url}/openapi.json", timeout=10).json()
        every = {f"{m.upper()} {p}" for p, ops in spec["paths"].items() for m in ops}
        assert every <= set(routes), sorted(every - set(routes))
        assert statuses[401] == 0  # with the token, a refusal is about the input, never auth
        assert set(without_token) <= {401}, without_token  # without it, nothing gets through
        # the session still answers, and takes a command once it is reset
        assert requests.get(f"{url}/api/status", headers=AUTH, timeout=10).status_code == 200
        assert requests.post(f"{url}/api/stop", headers=AUTH, timeout=10).status_code == 200
        session.wait(60)
        assert requests.post(f"{url}/api/reset", headers=AUTH, timeout=10).status_code == 200
        res = requests.post(f"{url}/api/command", json={"command": "open the microwave"}, headers=AUTH, timeout=10)
        assert res.status_code == 200, res.text
        assert session.wait(120) in ("review", "question", "failed"), session.status()
        assert requests.get(f"{url}/api/status", headers=AUTH, timeout=10).json()["command"] == "open the microwave"
