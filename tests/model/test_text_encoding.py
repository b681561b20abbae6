import pytest
import torch

from lerobot_robodreamer.text_encoding import HashedWordTextEncoder, check_text_encoder_fields, hash_ngrams, hash_words, make_text_encoder


def test_hashing_is_stable_and_handles_unknown_words():
    assert hash_words("Move red block", 4096, 8) == hash_words("move RED block", 4096, 8)
    ids = hash_words("zorp the blicket", 4096, 8)
    assert len(ids) == 3 and all(1 <= i < 4096 for i in ids)
    assert hash_words("a b c d e f", 4096, 4) == hash_words("a b c d", 4096, 4)


def test_hashed_encoder_masks_padding():
    enc = HashedWordTextEncoder(16, vocab_size=128, max_tokens=8)
    tokens, mask = enc(["pick red block", "move red block near blue block"])
    assert tokens.shape == (2, 6, 16)
    assert mask.sum(1).tolist() == [3, 6]


def test_bigrams_give_a_colour_its_role_and_keep_the_parameters():
    words = HashedWordTextEncoder(16, vocab_size=512, max_tokens=8)
    torch.manual_seed(0)
    bigrams = HashedWordTextEncoder(16, vocab_size=512, max_tokens=8, ngrams=2)
    assert words.state_dict().keys() == bigrams.state_dict().keys()  # same table: checkpoints are unchanged
    assert hash_ngrams("move red block", 512, 8, 2)[0] == 0 and hash_ngrams("near red block", 512, 8, 2)[1] != 0
    assert hash_ngrams("move red block", 512, 8, 2)[1] != hash_ngrams("near red block", 512, 8, 2)[1]
    assert hash_ngrams("red", 512, 8, 2) == [0] and hash_ngrams("", 512, 8, 2) == [0]
    # Before any training, the colour's embedding (position 1, before attention) differs by its verb only
    # with bigrams: words alone embed "red" after "move" and after "near" identically.
    for enc, differs in ((words, False), (bigrams, True)):
        ids = enc._ids(["move red block", "near red block"], lambda t: hash_words(t, 512, 8))
        emb = enc.embed(ids) + sum(enc.embed(enc._ids(["move red block", "near red block"],
                                                      lambda t, n=n: hash_ngrams(t, 512, 8, n))) for n in range(2, enc.ngrams + 1))
        assert (not torch.allclose(emb[0, 1], emb[1, 1])) == differs
    tokens, mask = bigrams(["pick red block", "move red block near blue block"])
    assert tokens.shape == (2, 6, 16) and mask.sum(1).tolist() == [3, 6]
    tokens.sum().backward()
    assert bigrams.embed.weight.grad[0].abs().sum() == 0  # "no bigram here" is the padding row: zero, never trained
    with pytest.raises(ValueError, match="ngrams must be >= 1"):
        HashedWordTextEncoder(16, ngrams=0)


def test_text_fields_are_checked_by_name():
    check_text_encoder_fields("hashed", None, 2)
    with pytest.raises(ValueError, match="text_ngrams"):
        check_text_encoder_fields("pretrained", "/some/t5", 2)
    with pytest.raises(ValueError, match="text_ngrams"):
        check_text_encoder_fields("hashed", None, 0)
    with pytest.raises(ValueError, match="text_encoder_path"):
        check_text_encoder_fields("pretrained", None, 1)
    with pytest.raises(ValueError, match="text_encoder must be"):
        check_text_encoder_fields("clip-please", None, 1)
    with pytest.raises(ValueError, match="applies to the hashed encoder only"):
        make_text_encoder("pretrained", 16, "/some/t5", 0, 16, ngrams=2)


def write_tiny_bert(path):
    from transformers import BertConfig, BertModel, BertTokenizerFast

    vocab = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "pick", "red", "block", "move", "near", "blue"]
    (path / "vocab.txt").write_text("\n".join(vocab) + "\n")
    BertTokenizerFast(vocab_file=str(path / "vocab.txt")).save_pretrained(path)
    config = BertConfig(vocab_size=len(vocab), hidden_size=8, num_hidden_layers=1, num_attention_heads=2,
                        intermediate_size=16, max_position_embeddings=32)
    torch.manual_seed(0)
    BertModel(config).save_pretrained(path)


def test_frozen_pretrained_encoder_loads_locally_and_caches_each_string_once(tmp_path):
    write_tiny_bert(tmp_path)
    enc = make_text_encoder("pretrained", 16, str(tmp_path), 0, 16)
    assert not any(p.requires_grad for p in enc.encoder.parameters())
    t1, m1 = enc(["pick red block", "move red block", "pick red block"])
    t2, _ = enc(["move red block", "near blue block"])
    assert enc.num_encoded == 3  # three distinct strings, each through the frozen encoder once
    assert t1.shape[0] == 3 and t1.shape[-1] == 16
    torch.testing.assert_close(t1[0], t1[2])
    torch.testing.assert_close(t1[1, : m1[1].sum()], t2[0, : m1[1].sum()])
    t1.sum().backward()
    assert enc.project.weight.grad is not None


def test_missing_pretrained_encoder_is_a_clear_error(tmp_path):
    with pytest.raises(OSError, match="Could not load the text encoder"):
        make_text_encoder("pretrained", 16, str(tmp_path / "nope"), 0, 16)
    with pytest.raises(ValueError, match="text_encoder_path"):
        make_text_encoder("pretrained", 16, None, 0, 16)
    with pytest.raises(ValueError, match="Unknown text encoder"):
        make_text_encoder("clip-please", 16, None, 0, 16)


VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "pick", "red", "block", "move", "near", "blue"]


def write_word_tokenizer(path):
    """A WordPiece tokenizer over a tiny vocabulary (any tokenizer works: the model path is what is tested)."""
    from transformers import BertTokenizerFast

    (path / "vocab.txt").write_text("\n".join(VOCAB) + "\n")
    BertTokenizerFast(vocab_file=str(path / "vocab.txt")).save_pretrained(path)


def _write_tiny_t5(path, model_class_name: str):
    import transformers
    from transformers import T5Config

    write_word_tokenizer(path)
    config = T5Config(vocab_size=len(VOCAB), d_model=8, d_kv=4, d_ff=16, num_layers=1, num_heads=2,
                      decoder_start_token_id=0)
    torch.manual_seed(0)
    getattr(transformers, model_class_name)(config).save_pretrained(path)


def write_tiny_t5_encoder(path):
    _write_tiny_t5(path, "T5EncoderModel")


def write_tiny_t5_full(path):
    """A full encoder-decoder T5 checkpoint: only its encoder must be loaded."""
    _write_tiny_t5(path, "T5Model")


def write_tiny_clip_text(path):
    from transformers import CLIPTextConfig, CLIPTextModel

    write_word_tokenizer(path)
    config = CLIPTextConfig(vocab_size=len(VOCAB), hidden_size=8, intermediate_size=16, num_hidden_layers=1,
                            num_attention_heads=2, max_position_embeddings=32, eos_token_id=3, bos_token_id=2, pad_token_id=0)
    torch.manual_seed(0)
    CLIPTextModel(config).save_pretrained(path)


@pytest.mark.parametrize("writer", [write_tiny_t5_encoder, write_tiny_t5_full, write_tiny_clip_text],
                         ids=["t5_encoder", "t5_full", "clip_text"])
def test_t5_encoder_and_clip_text_load_frozen_and_cache_each_string_once(tmp_path, writer, monkeypatch):
    writer(tmp_path)
    enc = make_text_encoder("pretrained", 16, str(tmp_path), 0, 16)
    name = type(enc.encoder).__name__
    assert name in {"T5EncoderModel", "CLIPTextTransformer"}, name  # T5: no decoder was built
    assert not any(p.requires_grad for p in enc.encoder.parameters())
    calls = []
    original = enc._encode_uncached
    monkeypatch.setattr(enc, "_encode_uncached", lambda texts: (calls.append(list(texts)), original(texts))[1])
    tokens, mask = enc(["pick red block", "near blue block", "pick red block"])
    enc(["near blue block", "move red block"])
    assert calls == [["pick red block", "near blue block"], ["move red block"]]  # each distinct string once
    assert enc.num_encoded == 3
    assert tokens.shape[0] == 3 and tokens.shape[-1] == 16 and mask.any(1).all()
    torch.testing.assert_close(tokens[0], tokens[2])
