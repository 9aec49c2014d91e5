"""The service's JSON decoder (:mod:`hmjax.serve.client_json`): the standard library's
``json.loads`` is the oracle for every document within the limits, and each limit is
checked at its boundary."""

from __future__ import annotations

import json
import math
import random

import pytest

from hmjax.serve.client_json import MAX_DEPTH, MAX_INTEGER, MAX_NUMBER_CHARS, loads
from hmjax.serve.errors import RequestError

WORDS = ["text", "voice", "a b", 'quo"te', "back\\slash", "ünï", "😀", "[{", "}]", "\\u005b"]


def _value(rng: random.Random, depth: int):
    """A random JSON value nesting at most ``depth`` more levels, inside every limit."""
    kind = rng.randrange(8 if depth > 0 else 6)
    if kind == 0:
        return rng.randint(-MAX_INTEGER, MAX_INTEGER)
    if kind == 1:
        return rng.uniform(-1e6, 1e6) * 10.0 ** rng.randint(-200, 200)
    if kind == 2:
        return rng.choice([True, False, None])
    if kind in (3, 4, 5):
        return "".join(rng.choice(WORDS) for _ in range(rng.randrange(4)))
    if kind == 6:
        return [_value(rng, depth - 1) for _ in range(rng.randrange(4))]
    return {rng.choice(WORDS) + str(i): _value(rng, depth - 1) for i in range(rng.randrange(4))}


def _nested(depth: int) -> str:
    return '{"a": ' * (depth - 1) + "[]" + "}" * (depth - 1)


def _refused(text, words: str, malformed: bool = True) -> None:
    with pytest.raises(RequestError) as caught:
        loads(text, "the request")
    assert words in str(caught.value), str(caught.value)
    assert caught.value.malformed is malformed
    assert caught.value.status == (400 if malformed else 422)


def test_documents_within_the_limits_equal_the_standard_library():
    rng = random.Random(0)
    for i in range(400):
        text = json.dumps(_value(rng, MAX_DEPTH - 1), ensure_ascii=bool(i % 2))
        assert loads(text, "x") == json.loads(text)
        assert loads(text.encode(), "x") == json.loads(text)  # an HTTP body: UTF-8 bytes


def test_nesting_is_limited_at_its_boundary_and_strings_do_not_count():
    assert loads(_nested(MAX_DEPTH), "x") == json.loads(_nested(MAX_DEPTH))
    _refused(_nested(MAX_DEPTH + 1), f"deeper than {MAX_DEPTH} levels")
    _refused("[" * 100_000 + "]" * 100_000, "deeper than")  # no RecursionError
    brackets = json.dumps({"s": "[" * 100 + '\\"{' * 50, "t": ["]]]]"]})
    assert loads(brackets, "x") == json.loads(brackets)


def test_numbers_are_limited_and_named_by_their_field():
    assert loads(f"[{MAX_INTEGER}, {-MAX_INTEGER}]", "x") == [MAX_INTEGER, -MAX_INTEGER]
    _refused(f'{{"sample_rate": {MAX_INTEGER + 1}}}', "sample_rate: the integer")
    _refused('{"sample_rate": 1' + "0" * 400 + "}", "(401 characters) is out of range")
    longest = "0." + "1" * (MAX_NUMBER_CHARS - 2)
    assert loads(f"[{longest}]", "x") == [float(longest)]
    _refused(f'{{"lag_s": {longest}1}}', f"lag_s: the number {longest[:12]}")
    _refused('{"a": {"b": [0, 1e999]}}', "a.b[1]: the number 1e999 overflows")
    for constant in ("NaN", "Infinity", "-Infinity"):
        _refused(f'{{"expressiveness": {constant}}}', f"expressiveness: {constant} is not")
    assert math.isfinite(loads("1e308", "x"))


def test_repeated_keys_and_bad_text():
    _refused('{"text": "a", "text": "b"}', "the key 'text' appears twice")
    _refused('[{"v": {"x": 1, "x": 1}}]', "the key 'x' appears twice")
    _refused('{"text": "hi \\ud800 there"}', "text: a lone surrogate (\\ud800) at character 3",
             malformed=False)  # fmt: skip
    _refused('{"v": ["ok", "\\udfff"]}', "v[1]: a lone surrogate (\\udfff)", malformed=False)
    _refused('{"\\ud800": 1}', "the request: a lone surrogate", malformed=False)
    assert loads('"\\ud83d\\ude00"', "x") == "😀"  # a pair is one character
    assert loads('"\\\\ud800"', "x") == "\\ud800"  # an escaped backslash, not an escape
    _refused(b'{"text": "caf\xe9"}', "not UTF-8 text (byte 13)")
    _refused("{oops", "the request is not JSON (")
    _refused("", "not JSON")
