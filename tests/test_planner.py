"""The planner against a recorded OpenAI-compatible server: the real client, real HTTP, canned answers."""

import json
import socket

import pytest

from llmhrc.core import MotionCall, Plan, SubTask, UnknownObjectError
from llmhrc.planner.ambiguity import Clarification
from llmhrc.planner.backends import (
    EmbeddedConfig,
    LLMResponseError,
    LLMTimeoutError,
    LLMUnavailableError,
    OpenAICompatibleBackend,
    OpenAIConfig,
    RecordedServer,
    Reply,
)
from llmhrc.planner.planner import Planner
from llmhrc.planner.schema import plan_to_json
from llmhrc.planner.validate import PlanRejectedError
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.learned import load_skill_declarations
from llmhrc.skills.paper import paper_skills_file
from llmhrc.skills.templates import paper_plan


@pytest.fixture(scope="module")
def warm():
    return instance("warm_up_apple", 0)


def _answer(plan: Plan) -> str:
    return json.dumps(plan_to_json(plan))


def _paper(inst) -> Plan:
    return Plan(paper_plan(inst.task.id, inst.scene).subtasks)


def _planner(server: RecordedServer, **kw) -> Planner:
    return Planner(server.backend(timeout_s=kw.pop("timeout_s", 10.0)), **kw)


def test_a_good_answer_becomes_a_feasible_plan_and_the_request_carries_schema_and_temperature_0(warm):
    with RecordedServer([Reply(_answer(_paper(warm)))]) as srv:
        r = _planner(srv).plan("warm up the apple", warm.scene, warm.goal)
    assert r.attempts == 1 and r.verdict.feasible, r.verdict.reason
    assert r.plan.subtasks[0].description == "open the microwave"
    assert r.plan.goal == warm.goal
    req = srv.requests[0]
    assert req["temperature"] == 0
    schema = req["response_format"]["json_schema"]["schema"]
    functions = {
        c["properties"]["function"]["const"]
        for c in schema["properties"]["subtasks"]["items"]["properties"]["calls"]["items"]["anyOf"]
    }
    assert functions == {
        "move_to_position",
        "base_cycle_move",
        "close_move",
        "gripper_control",
        "rotate_waist",
        "look_at",
    }
    system = req["messages"][0]["content"]
    assert "microwave_handle" in system and "There are multiple objects share the same name" in system
    assert req["messages"][1] == {"role": "user", "content": "warm up the apple"}


def test_an_invalid_answer_gets_one_repair_round_that_shows_the_model_its_error(warm):
    bad = Plan((SubTask("put", (MotionCall("move_to_position", ("banana",)), MotionCall("gripper_control", (0.5,)))),))
    good = Plan((SubTask("open the microwave", _paper(warm).subtasks[0].calls),))
    with RecordedServer([Reply(_answer(bad)), Reply(_answer(good))]) as srv:
        r = _planner(srv).plan("open the microwave", warm.scene)
    assert r.attempts == 2
    assert any("unknown object 'banana'" in p for p in r.problems)
    assert any("gripper width must be 0 to 0.13 m" in p for p in r.problems)
    repair = srv.requests[1]["messages"]
    assert repair[-2]["role"] == "assistant" and "banana" in repair[-2]["content"]
    assert "Your plan was rejected" in repair[-1]["content"] and "banana" in repair[-1]["content"]


def test_still_invalid_after_the_repair_round_is_a_clear_error(warm):
    with RecordedServer([Reply('{"subtasks": [{"description": "x", "calls": []}]}')]) as srv:
        with pytest.raises(PlanRejectedError, match="has no motion calls") as e:
            _planner(srv).plan("open the microwave", warm.scene)
    assert len(srv.requests) == 2
    assert e.value.problems


def test_a_truncated_answer_is_rejected_not_parsed(warm):
    cut = _answer(_paper(warm))[:80]
    with RecordedServer([Reply(cut, finish_reason="length")]) as srv:
        with pytest.raises(PlanRejectedError, match=r"cut off .*finish_reason=length"):
            _planner(srv).plan("warm up the apple", warm.scene)


def test_malformed_json_is_rejected_with_where_it_broke(warm):
    with RecordedServer([Reply('{"subtasks": [{"description": "open"')]) as srv:
        with pytest.raises(PlanRejectedError, match="neither JSON"):
            _planner(srv).plan("open the microwave", warm.scene)


def test_an_answer_in_the_papers_code_style_is_parsed_by_the_ast_whitelist(warm):
    code = "```python\nmove_to_position(microwave_knob)\ngripper_control(close)\nrotate_waist(90)\n```"
    with RecordedServer([Reply(code)]) as srv:
        r = _planner(srv).plan("power on the microwave", warm.scene, (warm.goal[2],))
    assert [str(c) for c in r.plan.calls()][:3] == [
        "move_to_position(microwave_knob)",
        "gripper_control(close)",
        "rotate_waist(90)",
    ]
    assert r.verdict.feasible, r.verdict.reason


def test_code_that_tries_to_run_python_is_rejected(warm):
    with RecordedServer([Reply("import os\nos.system('touch /tmp/pwned')")]) as srv:
        with pytest.raises(PlanRejectedError, match="not allowed"):
            _planner(srv).plan("open the microwave", warm.scene)


def test_an_ambiguous_command_is_a_question_and_the_model_is_not_asked():
    inst = instance("put_stack", 0)
    with RecordedServer([Reply("{}")]) as srv:
        out = _planner(srv).plan("pick up the cup", inst.scene)
    assert isinstance(out, Clarification)
    assert out.question == "There are multiple objects share the same name, which one do you prefer?"
    assert out.choices[:2] == ("cup1", "cup2")
    assert srv.requests == []


def test_a_position_word_is_resolved_before_the_model_sees_the_command():
    inst = instance("put_stack", 0)
    n = len(inst.scene.of_class("cup"))
    plan = Plan((SubTask("x", (MotionCall("move_to_position", (f"cup{n}",)),)),))
    with RecordedServer([Reply(_answer(plan))]) as srv:
        r = _planner(srv).plan("move to the right cup", inst.scene)
    assert r.command == f"move to cup{n}"
    assert srv.requests[0]["messages"][1]["content"] == f"move to cup{n}"


def test_a_command_naming_an_object_the_scene_lacks_fails_before_asking(warm):
    scene = instance("open_microwave", 1).scene
    assert "plate" not in scene
    with RecordedServer([Reply("{}")]) as srv, pytest.raises(UnknownObjectError, match="perception sees no plate"):
        _planner(srv).plan("put the apple on the plate", scene)
    assert srv.requests == []


def test_a_learned_skill_is_offered_and_a_synonym_snaps_to_the_librarys_name():
    inst = instance("roast_apple", 0)
    skills = load_skill_declarations(paper_skills_file())
    plan = Plan((SubTask("close the oven", (MotionCall("dmp_publish", ("close_oven_handle",)),)),))
    with RecordedServer([Reply(_answer(plan))]) as srv:
        r = _planner(srv, learned=skills).plan("close the oven", inst.scene)
    assert [str(c) for c in r.plan.calls()] == ["dmp_publish(close_oven)"]
    assert r.notes and "close_oven" in r.notes[0]
    schema = json.dumps(srv.requests[0]["response_format"])
    assert '"open_oven_handle_ex"' in schema and "dmp_publish" in srv.requests[0]["messages"][0]["content"]


def test_http_500_is_a_clear_error():
    inst = instance("open_microwave", 0)
    with RecordedServer([Reply("model crashed", status=500)]) as srv:
        with pytest.raises(LLMResponseError, match="HTTP 500"):
            _planner(srv).plan("open the microwave", inst.scene)


def test_a_body_that_is_not_json_is_a_clear_error():
    inst = instance("open_microwave", 0)
    with RecordedServer([Reply(raw_body="<html>gateway</html>")]) as srv:
        with pytest.raises(LLMResponseError, match=r"not a chat completion|without choices"):
            _planner(srv).plan("open the microwave", inst.scene)


def test_a_slow_server_times_out_with_a_clear_error():
    inst = instance("open_microwave", 0)
    with RecordedServer([Reply("{}", delay_s=3.0)]) as srv:
        with pytest.raises(LLMTimeoutError, match=r"did not answer within 0\.5 s"):
            _planner(srv, timeout_s=0.5).plan("open the microwave", inst.scene)


def test_a_dead_server_is_a_clear_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    backend = OpenAICompatibleBackend(OpenAIConfig(f"http://127.0.0.1:{port}/v1", "m", timeout_s=2, max_retries=0))
    inst = instance("open_microwave", 0)
    with pytest.raises(LLMUnavailableError, match="cannot reach the LLM"):
        Planner(backend).plan("open the microwave", inst.scene)


def test_retries_ride_out_one_server_error():
    inst = instance("open_microwave", 0)
    good = _answer(Plan((SubTask("open", _paper(inst).subtasks[0].calls),)))
    with RecordedServer([Reply("busy", status=503), Reply(good)]) as srv:
        backend = OpenAICompatibleBackend(OpenAIConfig(srv.base_url, "m", timeout_s=5, max_retries=2))
        r = Planner(backend).plan("open the microwave", inst.scene, inst.goal)
    assert r.verdict.feasible and len(srv.requests) == 2


def test_a_missing_gguf_file_says_which_path():
    with pytest.raises(LLMUnavailableError, match="does not exist"):
        EmbeddedConfig(gguf="/nonexistent/model.gguf").model_path()


def test_no_provider_configured_says_how_to_give_one(monkeypatch):
    monkeypatch.delenv("LLMHRC_LLM_BASE_URL", raising=False)
    with pytest.raises(LLMUnavailableError, match="--base-url"):
        OpenAIConfig.from_env()


def test_provider_settings_come_from_flags_then_env_then_the_config_file(tmp_path, monkeypatch):
    cfg = tmp_path / "config.toml"
    cfg.write_text('[llm]\nbase_url = "http://file:1/v1"\nmodel = "from-file"\napi_key = "k-file"\ntimeout_s = 7\n')
    monkeypatch.setenv("LLMHRC_CONFIG", str(cfg))
    monkeypatch.delenv("LLMHRC_LLM_BASE_URL", raising=False)
    monkeypatch.delenv("LLMHRC_LLM_MODEL", raising=False)
    c = OpenAIConfig.from_env()
    assert (c.base_url, c.model, c.api_key, c.timeout_s) == ("http://file:1/v1", "from-file", "k-file", 7.0)
    monkeypatch.setenv("LLMHRC_LLM_MODEL", "from-env")
    assert OpenAIConfig.from_env().model == "from-env"
    assert OpenAIConfig.from_env(base_url="http://flag:2/v1", model="from-flag").model == "from-flag"


def test_a_broken_config_file_is_a_clear_error(tmp_path, monkeypatch):
    from llmhrc.core.config import ConfigError

    cfg = tmp_path / "config.toml"
    cfg.write_text("[llm\nbase_url = ")
    monkeypatch.setenv("LLMHRC_CONFIG", str(cfg))
    monkeypatch.delenv("LLMHRC_LLM_BASE_URL", raising=False)
    with pytest.raises(ConfigError, match="fix or remove it"):
        OpenAIConfig.from_env()


def test_skill_mode_expands_the_models_template_choice_into_the_papers_plan(warm):
    answer = json.dumps({"skills": [{"template": "warm_up", "object": "apple"}]})
    with RecordedServer([Reply(answer)]) as srv:
        r = _planner(srv, mode="skills").plan("heat the apple", warm.scene, warm.goal)
    assert r.verdict.feasible, r.verdict.reason
    assert [st.description for st in r.plan.subtasks][-1] == "power on the microwave"
    schema = srv.requests[0]["response_format"]["json_schema"]["schema"]
    options = schema["properties"]["skills"]["items"]["anyOf"]
    put = next(o for o in options if o["properties"]["template"]["const"] == "put")
    assert "banana" not in put["properties"]["object"]["enum"] and "apple" in put["properties"]["object"]["enum"]
    assert "microwave" in put["properties"]["destination"]["enum"]


def test_skill_mode_rejects_an_unknown_template_and_repairs(warm):
    bad = json.dumps({"skills": [{"template": "teleport", "object": "apple"}]})
    good = json.dumps({"skills": [{"template": "open", "appliance": "microwave"}]})
    with RecordedServer([Reply(bad), Reply(good)]) as srv:
        r = _planner(srv, mode="skills").plan("open it", warm.scene, (warm.goal[0],))
    assert r.attempts == 2 and "unknown template 'teleport'" in r.problems[0]


def test_retrieved_examples_are_shown_as_earlier_turns(warm):
    answer = json.dumps({"skills": [{"template": "open", "appliance": "microwave"}]})
    shots = [("open the oven", '{"skills":[{"template":"open","appliance":"oven"}]}')]
    with RecordedServer([Reply(answer)]) as srv:
        planner = _planner(srv, mode="skills")
        planner.examples = lambda cmd: shots
        planner.plan("open the microwave", warm.scene)
    roles = [m["role"] for m in srv.requests[0]["messages"]]
    assert roles == ["system", "user", "assistant", "user"]
    assert srv.requests[0]["messages"][1]["content"] == "open the oven"


class _Trickle:
    """A raw HTTP server that sends its headers, then one byte of body every ``period_s``: for ever."""

    def __init__(self, period_s: float) -> None:
        import threading

        self.period_s = period_s
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}/v1"

    def _serve(self) -> None:
        import time

        self.sock.settimeout(0.2)
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            with conn:
                conn.settimeout(2.0)
                try:
                    conn.recv(65536)
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: 100000\r\n\r\n")
                    while not self.stop.is_set():
                        conn.sendall(b" ")
                        time.sleep(self.period_s)
                except OSError:
                    continue

    def close(self) -> None:
        self.stop.set()
        self.sock.close()
        self.thread.join(5.0)


def test_the_timeout_is_one_deadline_even_for_a_server_that_trickles_bytes():
    import time

    server = _Trickle(period_s=0.3)
    try:
        backend = OpenAICompatibleBackend(OpenAIConfig(server.base_url, "m", timeout_s=2.0, max_retries=2))
        t0 = time.monotonic()
        with pytest.raises(LLMTimeoutError) as info:
            backend.complete([{"role": "user", "content": "hi"}])
        took = time.monotonic() - t0
    finally:
        server.close()
    assert took < 3.0, took  # once: 185 s for a 5-s timeout, as each byte reset a per-read timeout
    message = str(info.value)
    assert "was still sending its reply" in message and "within 2 s" in message
    assert "cannot reach" not in message


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[" * 100_000, "nests too deeply"),
        ('{"choices": [{"message": {"content": "x"}}], "usage": ' + "1" * 5000 + "}", "too long"),
        ('{"choices": []}', "without choices"),
        ('{"choices": [{"message": {"content": 42}}]}', "content is not text"),
    ],
)
def test_a_hostile_reply_is_a_clear_response_error(body, message):
    with RecordedServer([Reply(raw_body=body)]) as srv:
        backend = OpenAICompatibleBackend(OpenAIConfig(srv.base_url, "m", timeout_s=5, max_retries=0))
        with pytest.raises(LLMResponseError, match=message):
            backend.complete([{"role": "user", "content": "hi"}])
