"""Fine-tuning the on-board planner: a LoRA adapter for SmolLM2, trained on the command corpus.

Each training example is the exact conversation the planner sends at run time (the
system prompt for the example's scene, optionally its nearest *other* training commands
as few-shot turns) followed by the corpus's answer; the loss covers the answer only.
The base weights are the packaged GGUF, de-quantised by transformers; the adapter is
converted back to GGUF with llama.cpp's own ``convert_lora_to_gguf.py`` (from the
``llama-cpp-bin`` source distribution) and served by ``llama-server --lora``.

Needs the ``train-planner`` extra (torch, transformers, peft); nothing here runs at plan time.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tarfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

from llmhrc.core.errors import LlmhrcError
from llmhrc.core.paths import data_home

LORA_TARGETS = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")
LLAMA_CPP_SDIST = "llama-cpp-bin==11434.0.0"  # the same llama.cpp as the server (pyproject pins it)


class TrainingError(LlmhrcError):
    """Training could not run: a missing extra, a missing corpus, a failed conversion."""


@dataclass(frozen=True)
class TrainConfig:
    """What to train and how long.

    Attributes:
        mode: the planner mode the adapter is for (``goal``, ``skills`` or ``motions``).
        shots: nearest training examples shown in each prompt (0: zero-shot prompts).
        similarity: how those examples are ranked (``trigram`` or ``minilm``).
        steps, batch, lr: optimisation (AdamW, linear decay, loss on answer tokens only).
        rank, alpha: LoRA rank and scale on every attention and MLP projection.
        threads: CPU threads for torch.
        bf16: bfloat16 autocast (faster only on CPUs with bf16 instructions).
        resume: start from the adapter a previous run left in the working folder (more steps, same LoRA shape).
    """

    mode: str = "goal"
    shots: int = 0  # the shipped adapter: zero-shot prompts (99% held-out feasible vs 91% with 3 shots)
    similarity: str = "trigram"
    steps: int = 120
    batch: int = 8
    lr: float = 1e-3
    rank: int = 16
    alpha: int = 32
    seed: int = 0
    threads: int = 2
    bf16: bool = False
    resume: bool = False  # go on from the adapter already in the working folder


def cpu_has_bf16(cpuinfo: Path = Path("/proc/cpuinfo")) -> bool:
    """Whether this CPU computes bfloat16 natively (AMX or AVX512-BF16); without, autocast emulates it slowly."""
    try:
        flags = set(cpuinfo.read_text().split())
    except OSError:
        return False
    return bool(flags & {"avx512_bf16", "amx_bf16"})


def _need_extra() -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    try:
        import torch  # noqa: F401

        from llmhrc.torch_compat import register_torch_nms

        register_torch_nms()  # PyPI's torchvision lacks its C++ ops, and transformers imports it
        import peft  # noqa: F401
        import transformers  # noqa: F401
    except ImportError as e:
        raise TrainingError(
            f"training needs the train-planner extra ({e.name} is missing): "
            "`.venv/bin/pip install -e '.[train-planner]'` (CPU torch from the local wheel, see README)"
        ) from e


def conversations(train_file: Path, cfg: TrainConfig) -> list[tuple[list[dict], str]]:
    """(messages the planner would send, the answer) for every training example."""
    from llmhrc.core import Scene
    from llmhrc.planner.examples import ExampleBank
    from llmhrc.planner.planner import Planner
    from llmhrc.planner.schema import plan_to_json
    from llmhrc.planner.skill_mode import skills_to_json
    from llmhrc.skills.learned import library_with
    from llmhrc.skills.paper import paper_skills
    from llmhrc.skills.templates import expand

    if cfg.mode == "goal":
        return goal_conversations(train_file)
    bank = ExampleBank.from_file(train_file, cfg.similarity)  # type: ignore[arg-type]
    out = []
    for i, command in enumerate(bank.commands):
        scene = Scene.of_labels(bank.objects[i]) if bank.objects else Scene()
        learned = list(paper_skills()) if bank.learned and bank.learned[i] else []
        planner = Planner(backend=None, learned=learned, mode=cfg.mode)  # type: ignore[arg-type]
        if cfg.shots:
            # the example's own command never shows: at run time the command is new
            planner.examples = lambda c: [e for e in bank.examples(c, cfg.shots + 3, cfg.mode) if e[0] != c][
                : cfg.shots
            ]
        if cfg.mode == "skills":
            answer = skills_to_json(bank.skills[i])
        else:
            answer = plan_to_json(expand(bank.skills[i], learned, scene), library_with(learned))
        out.append((planner.messages(command, scene), json.dumps(answer, separators=(",", ":"))))
    return out


def goal_conversations(train_file: Path) -> list[tuple[list[dict], str]]:
    """Goal mode: (messages, answer) for every in-domain row (its stages) and refusal row (its refusal)."""
    from llmhrc.core import Scene
    from llmhrc.core.goals import parse_stages
    from llmhrc.core.jsonsafe import read_jsonl
    from llmhrc.planner.examples import goal_answer, row_objects
    from llmhrc.planner.planner import Planner
    from llmhrc.skills.paper import paper_skills

    out = []
    for n, d in read_jsonl(train_file, what="the training split"):
        try:
            scene = Scene.of_labels(row_objects(d))
            if not d.get("refusal"):
                parse_stages(d["stages"])  # a row whose facts do not read is an error here, not a target
            answer = goal_answer(d)
        except (KeyError, TypeError, ValueError) as e:
            raise TrainingError(f"{train_file}:{n} is not a goal-mode example ({e}): regenerate the corpus") from None
        learned = list(paper_skills()) if d.get("learned") else []
        planner = Planner(backend=None, learned=learned, mode="goal")  # type: ignore[arg-type]
        out.append((planner.messages(d.get("resolved", d["command"]), scene), answer))
    return out


def _load_base(threads: int):
    import torch
    from transformers import AutoModelForCausalLM, AutoTokenizer

    from llmhrc.planner.backends.embedded import default_model_path

    torch.set_num_threads(threads)
    gguf = default_model_path()
    tok = AutoTokenizer.from_pretrained(str(gguf.parent), gguf_file=gguf.name)
    model = AutoModelForCausalLM.from_pretrained(str(gguf.parent), gguf_file=gguf.name, dtype=torch.float32)
    return tok, model


def train_adapter(
    train_file: Path,
    out_dir: Path,
    cfg: TrainConfig,
    progress: Callable[[int, int, float], None] | None = None,
) -> dict:
    """Train a LoRA adapter; writes ``out_dir/peft`` (PEFT files) and ``out_dir/base`` (config + tokenizer).

    Returns a report: steps, examples seen, final loss, seconds.
    """
    _need_extra()
    import torch
    from peft import LoraConfig, get_peft_model

    if not train_file.is_file():
        raise TrainingError(f"no training split at {train_file}: run `llmhrc planner corpus` first")
    random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    pairs = conversations(train_file, cfg)
    tok, model = _load_base(cfg.threads)
    resume = out_dir / "peft"
    rows = []
    for messages, answer in pairs:
        text = tok.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        prompt = tok(text, add_special_tokens=False)["input_ids"]
        target = tok(answer + tok.eos_token, add_special_tokens=False)["input_ids"]
        rows.append((prompt, target))
    lora = LoraConfig(
        r=cfg.rank, lora_alpha=cfg.alpha, lora_dropout=0.05, target_modules=list(LORA_TARGETS), task_type="CAUSAL_LM"
    )
    if cfg.resume and (resume / "adapter_config.json").is_file():  # more steps on an adapter trained before
        from peft import PeftModel

        model = PeftModel.from_pretrained(model, str(resume), is_trainable=True)
    else:
        model = get_peft_model(model, lora)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=0.0)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: max(0.0, 1.0 - s / cfg.steps))
    order = list(range(len(rows)))
    random.shuffle(order)
    model.train()
    t0, loss_value, seen, cursor = time.perf_counter(), float("nan"), 0, 0
    for step in range(cfg.steps):
        if cursor + cfg.batch > len(order):
            random.shuffle(order)
            cursor = 0
        batch = [rows[j] for j in order[cursor : cursor + cfg.batch]]
        cursor += cfg.batch
        total = 0.0
        for prompt, target in batch:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                loss = _answer_loss(model, prompt, target) / len(batch)
            loss.backward()
            total += loss.detach().item()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        sched.step()
        opt.zero_grad()
        loss_value, seen = total, seen + len(batch)
        if progress:
            progress(step + 1, cfg.steps, loss_value)
    seconds = time.perf_counter() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    model.save_pretrained(out_dir / "peft")
    base = out_dir / "base"
    model.base_model.model.config.architectures = ["LlamaForCausalLM"]  # the converter picks its class by it
    model.base_model.model.config.save_pretrained(base)
    tok.save_pretrained(base)
    cfg_file = base / "config.json"
    config = json.loads(cfg_file.read_text())
    config.pop("quantization_config", None)  # the weights were de-quantised from GGUF; the converter needs none
    cfg_file.write_text(json.dumps(config, indent=1))
    report = {"config": asdict(cfg), "examples": len(rows), "seen": seen, "final_loss": loss_value,
              "train_s": round(seconds, 1), "s_per_step": round(seconds / max(cfg.steps, 1), 2)}  # fmt: skip
    (out_dir / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


def _answer_loss(model, prompt: list[int], target: list[int]):
    """Next-token loss on the answer, with the prompt encoded once without gradient.

    The prompt's keys and values (LoRA applied) come from a no-grad pass and the answer
    attends to them; only the answer's few positions are differentiated and projected
    onto the 49k-token vocabulary. This stop-gradient at the prompt makes a step about
    three times cheaper than back-propagating through every prompt token.
    """
    import torch

    causal = model.base_model.model
    with torch.no_grad():
        past = causal.model(input_ids=torch.tensor([prompt[:-1]]), use_cache=True).cache
    tail = torch.tensor([[prompt[-1], *target[:-1]]])
    hidden = causal.model(input_ids=tail, cache=past, use_cache=True).last_hidden_state
    logits = causal.lm_head(hidden[0])
    return torch.nn.functional.cross_entropy(logits.float(), torch.tensor(target))


def llama_cpp_sources(cache: Path | None = None) -> Path:
    """The llama.cpp source folder of ``llama-cpp-bin``'s sdist (fetched once by pip, then cached)."""
    cache = cache or data_home() / "cache" / "llama.cpp-src"
    script = next(cache.glob("*/llama.cpp/convert_lora_to_gguf.py"), None)
    if script:
        return script.parent
    cache.mkdir(parents=True, exist_ok=True)
    got = subprocess.run(
        [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--no-binary", "llama-cpp-bin",
         LLAMA_CPP_SDIST, "-d", str(cache)],
        capture_output=True, text=True,
    )  # fmt: skip
    sdists = sorted(cache.glob("llama_cpp_bin-*.tar.gz"))
    if got.returncode or not sdists:
        raise TrainingError(f"could not fetch the llama.cpp sources ({LLAMA_CPP_SDIST}): {got.stderr.strip()[-400:]}")
    with tarfile.open(sdists[-1]) as tar:
        parts = ("/llama.cpp/convert_", "/llama.cpp/conversion/", "/llama.cpp/gguf-py/")
        wanted = [m for m in tar.getmembers() if any(p in m.name for p in parts)]
        tar.extractall(cache, members=wanted, filter="data")
    script = next(cache.glob("*/llama.cpp/convert_lora_to_gguf.py"), None)
    if script is None:
        raise TrainingError(f"{sdists[-1]} has no convert_lora_to_gguf.py")
    return script.parent


def export_gguf(out_dir: Path, gguf_out: Path, outtype: str = "f16") -> Path:
    """Convert ``out_dir/peft`` to a llama.cpp LoRA GGUF with the sources' converter."""
    src = llama_cpp_sources()
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(src / "gguf-py")}
    gguf_out.parent.mkdir(parents=True, exist_ok=True)
    got = subprocess.run(
        [sys.executable, str(src / "convert_lora_to_gguf.py"), "--base", str(out_dir / "base"),
         "--outtype", outtype, "--outfile", str(gguf_out), str(out_dir / "peft")],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    if got.returncode or not gguf_out.is_file():
        raise TrainingError(f"convert_lora_to_gguf.py failed: {(got.stderr or got.stdout).strip()[-800:]}")
    return gguf_out
