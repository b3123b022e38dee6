"""The coil-fault channel's schema (maglev_ros.coil_fault_channel): the driver's reports and the
controller's acknowledgements go through, anything else is refused with the reason."""

import pytest

from maglev_ros import coil_fault_channel

COILS = ("A", "A'", "G", "H")


def test_a_report_and_an_acknowledgement_go_through_unchanged():
    r = coil_fault_channel.Report(3, 1_000_000, ("G",), "coil G open")
    assert coil_fault_channel.decode_report(coil_fault_channel.encode_report(r), COILS) == r
    assert coil_fault_channel.decode_ack(coil_fault_channel.encode_ack(7)) == 7


@pytest.mark.parametrize("text, why", [
    ("not json", r"^not JSON"), ("[1]", r"^a JSON object expected"),
    ('{"coils": "G", "id": 1}', r"^coils = "), ('{"id": 1, "coils": []}', r"^coils = "),
    ('{"id": 1, "coils": ["Z"]}', r"^coils = "), ('{"id": 1, "coils": [1]}', r"^coils = "),
    ('{"id": 0, "coils": ["G"]}', r"^id = "), ('{"id": true, "coils": ["G"]}', r"^id = "),
    ('{"id": 1, "coils": ["G"], "t_ns": -1}', r"^t_ns = "),
    ('{"id": 1, "coils": ["G"], "text": 5}', r"^text = "),
    ('{"id": 1, "coils": ["G"], "x": 1}', r"^unknown fields \['x'\]"),
])
def test_a_malformed_report_is_refused_with_the_reason(text, why):
    # a string of coil names is not a list of them: "G" must not read as ["G"]; the reason
    # names the field at fault (the message starts with it)
    with pytest.raises(ValueError, match=why):
        coil_fault_channel.decode_report(text, COILS)


@pytest.mark.parametrize("text, why", [
    ("", r"^not JSON"), ("{}", r"^id = 'None'"), ('{"id": "1"}', r"^id = '1'"),
    ('{"id": 1.0}', r"^id = '1.0'"), ('{"id": -3}', r"^id = '-3'"),
    ('{"id": 1, "more": 2}', r"^unknown fields \['more'\]"), ("null", r"^a JSON object"),
])
def test_a_malformed_acknowledgement_is_refused_with_the_reason(text, why):
    with pytest.raises(ValueError, match=why):
        coil_fault_channel.decode_ack(text)
