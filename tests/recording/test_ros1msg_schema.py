"""The ros1msg schemas of signal channels: fields <-> schema text."""

from __future__ import annotations

import pytest

from rastflow.recording.schemas import ros1msg_definition, ros1msg_fields


@pytest.mark.parametrize(("fields", "text"), [
    (("tension", "speed"), "float64 tension\nfloat64 speed"),
    (("q[0]", "q[1]", "p_s"), "float64[2] q\nfloat64 p_s"),
    (("x[0]",), "float64[1] x"),
    ((), ""),
])
def test_identifier_names_and_vector_ports_round_trip(fields, text):
    assert ros1msg_definition(fields) == text
    assert ros1msg_fields(text) == fields


def test_other_names_become_unique_identifiers_of_the_same_layout():
    fields = ("a-b", "a_b", "q[1]", "q[0]", "9lives")
    text = ros1msg_definition(fields)
    names = ros1msg_fields(text)
    assert len(names) == len(fields) and len(set(names)) == len(names)
    assert names[1] == "a_b"


def test_parser_ignores_comments_and_constants_and_refuses_other_types():
    assert ros1msg_fields("# header\nfloat64  a  # m\nfloat64 B=1\n\nfloat64[3] v") == (
        "a", "v[0]", "v[1]", "v[2]")
    with pytest.raises(ValueError, match="float64 values only"):
        ros1msg_fields("int32 count")
