"""all-MiniLM-L6-v2 in numpy: BERT's tokenizer and forward pass, no torch, from the packaged weights."""

import numpy as np
import pytest

from llmhrc.planner.embedding import EmbeddingModelError, SentenceEmbedder, default_embedder, read_safetensors


def test_the_wordpiece_tokenizer_lowercases_splits_punctuation_and_wraps_in_cls_sep():
    tok = default_embedder().tokenizer
    # ids as the reference BertTokenizer of the model gives them
    assert tok.encode("Clean the table, please!") == [101, 4550, 1996, 2795, 1010, 3531, 999, 102]
    ids = tok.encode("put cup1 on the storage_box")
    assert ids[0] == tok.cls and ids[-1] == tok.sep and tok.unk not in ids
    assert len(tok.encode("word " * 500)) == 128  # truncated, still closed by [SEP]


def test_embeddings_are_unit_vectors_where_paraphrases_sit_closer_than_other_tasks():
    e = default_embedder().embed(["warm up the apple", "heat the apple in the microwave", "close the oven door"])
    assert e.shape == (3, 384) and np.allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    sims = e @ e.T
    assert sims[0, 1] > sims[0, 2] + 0.1
    alone, batched = default_embedder().embed(["warm up the apple"])[0], e[0]
    assert np.allclose(alone, batched, atol=1e-5)  # padding in a batch changes nothing


def test_missing_or_corrupt_model_files_are_a_clear_error(tmp_path):
    with pytest.raises(EmbeddingModelError, match="reinstall"):
        SentenceEmbedder(tmp_path)
    broken = tmp_path / "model.safetensors"
    broken.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json")
    with pytest.raises(EmbeddingModelError, match="not a readable safetensors file"):
        read_safetensors(broken)
