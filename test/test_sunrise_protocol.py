"""Codec and framing of the Sunrise command channel (no sockets)."""

from __future__ import annotations

import math

import pytest
from helpers import same_float as _same
from helpers import unchecked as _unchecked
from hypothesis import given, settings
from hypothesis import strategies as st

from pegimp_ros.core.impedance import (
    PARAMETER_NAMES,
    PEGS,
    RENDERABLE_LIMITS,
    ImpedanceError,
    ImpedanceParameters,
)
from pegimp_ros.robot.base import WrenchSample
from pegimp_ros.robot.errors import ProtocolError
from pegimp_ros.robot.sunrise import protocol as p

VALID = ImpedanceParameters(350.0, 350.0, 500.0, 20.0, 35.0, 35.0, 0.7, 0.7)


# --- strategies ---------------------------------------------------------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
measurement = st.one_of(finite, st.just(math.nan))
request_ids = st.integers(1, p.MAX_REQUEST_ID)
texts = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=200)
tokens = st.from_regex(r"[A-Za-z0-9_.:=/+-]{1,64}", fullmatch=True)


@st.composite
def parameter_sets(draw: st.DrawFn) -> ImpedanceParameters:
    return ImpedanceParameters(*(
        draw(st.floats(RENDERABLE_LIMITS[name].low, RENDERABLE_LIMITS[name].high))
        for name in PARAMETER_NAMES))


messages = st.one_of(
    st.builds(p.Hello, tokens, st.integers(1, p.MAX_REQUEST_ID),
              st.from_regex(r"[A-Za-z0-9_.:=/+-]{16,64}", fullmatch=True)),
    st.builds(p.Welcome, tokens, st.integers(1, p.MAX_REQUEST_ID)),
    st.builds(p.Welcome, tokens, st.just(p.PROTOCOL_VERSION), st.just(p.FriStatus()),
              st.sampled_from(p.ROBOT_STATES)),
    st.builds(p.Status, request_ids, st.builds(
        p.FriStatus, st.sampled_from(p.FRI_STATES), tokens, st.integers(0, p.MAX_FRI_PERIOD_MS),
        st.sampled_from(p.FRI_QUALITIES), texts.filter(lambda t: t == t.strip())),
        st.sampled_from(p.ROBOT_STATES)),
    st.builds(p.RunTrial, request_ids, st.integers(0, p.MAX_TRIAL_ID), st.sampled_from(PEGS),
              st.floats(1e-3, p.MAX_TRIAL_TIMEOUT_S), parameter_sets()),
    st.builds(p.Accepted, request_ids, st.integers(0, p.MAX_TRIAL_ID)),
    st.builds(p.Wrench, request_ids, st.builds(
        WrenchSample, finite, st.tuples(measurement, measurement, measurement),
        st.tuples(measurement, measurement, measurement), measurement)),
    st.builds(p.Result, request_ids, st.sampled_from(p.OUTCOMES), measurement, measurement,
              finite, st.integers(0, p.MAX_TRIAL_ID), st.sampled_from(p.ROT_DAMPING_MODES),
              tokens, texts.filter(lambda t: not t.startswith(" "))),
    st.builds(p.Abort, request_ids, request_ids),
    st.builds(p.Ok, request_ids),
    st.builds(p.Ping, request_ids),
    st.builds(p.Pong, request_ids),
    st.builds(p.Error, st.integers(0, p.MAX_REQUEST_ID), st.sampled_from(p.ERROR_CODES), texts),
)


def _equal(a: p.Message, b: p.Message) -> bool:
    if isinstance(a, p.Wrench) and isinstance(b, p.Wrench):
        values_a = (a.sample.t_s, *a.sample.force, *a.sample.torque, a.sample.tcp_z_m)
        values_b = (b.sample.t_s, *b.sample.force, *b.sample.torque, b.sample.tcp_z_m)
        return a.request_id == b.request_id and all(map(_same, values_a, values_b))
    if isinstance(a, p.Result) and isinstance(b, p.Result):
        return (_same(a.insertion_depth_m, b.insertion_depth_m)
                and _same(a.final_z_m, b.final_z_m)
                and a.__dict__ | {"insertion_depth_m": 0, "final_z_m": 0}
                == b.__dict__ | {"insertion_depth_m": 0, "final_z_m": 0})
    return a == b


# --- round trips --------------------------------------------------------------------------------
@settings(max_examples=300, deadline=None)
@given(messages)
def test_every_message_round_trips(message: p.Message) -> None:
    line = p.encode(message)
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    assert len(line) <= p.MAX_LINE_BYTES
    assert all(0x20 <= byte <= 0x7E for byte in line[:-1])
    assert _equal(p.decode(line[:-1]), message)


@settings(max_examples=100, deadline=None)
@given(st.lists(messages, min_size=1, max_size=8), st.data())
def test_stream_of_messages_survives_any_segmentation(batch: list[p.Message],
                                                      data: st.DataObject) -> None:
    stream = b"".join(p.encode(m) for m in batch)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=12)))
    reader = p.LineReader()
    decoded: list[p.Message] = []
    for start, end in zip([0, *cuts], [*cuts, len(stream)]):
        reader.feed(stream[start:end])
        while (line := reader.next_line()) is not None:
            decoded.append(p.decode(line))
    assert len(decoded) == len(batch)
    assert all(_equal(a, b) for a, b in zip(decoded, batch))


def test_lines_reassemble_at_every_byte_boundary() -> None:
    stream = (p.encode(p.RunTrial(7, 3, "hexagon", 30.0, VALID)) + p.encode(p.Ping(8))
              + p.encode(p.Wrench(7, WrenchSample(0.01, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), -0.15))))
    expected = [p.decode(line) for line in stream.split(b"\n")[:-1]]
    for cut in range(len(stream) + 1):
        reader = p.LineReader()
        got: list[p.Message] = []
        for chunk in (stream[:cut], stream[cut:]):
            reader.feed(chunk)
            while (line := reader.next_line()) is not None:
                got.append(p.decode(line))
        assert got == expected, f"cut at byte {cut}"
    # One byte at a time as well.
    reader = p.LineReader()
    got = []
    for index in range(len(stream)):
        reader.feed(stream[index:index + 1])
        while (line := reader.next_line()) is not None:
            got.append(p.decode(line))
    assert got == expected


# --- framing errors -----------------------------------------------------------------------------
def test_oversized_line_is_rejected_once_and_reading_continues() -> None:
    reader = p.LineReader()
    reader.feed(b"PING 1\n" + b"x" * 5000)
    assert reader.next_line() == "PING 1"
    with pytest.raises(p.LineTooLongError, match="1024"):
        reader.next_line()
    assert reader.pending_bytes == 0  # nothing of the long line is kept
    reader.feed(b"y" * 3000 + b"\nPONG 2\n")
    assert reader.next_line() == "PONG 2"
    assert reader.next_line() is None


def test_line_limit_is_exactly_1024_bytes_including_newline() -> None:
    reader = p.LineReader()
    reader.feed(b"a" * 1023 + b"\n" + b"b" * 1024 + b"\nPING 3\n")
    assert reader.next_line() == "a" * 1023
    with pytest.raises(p.LineTooLongError):
        reader.next_line()
    assert reader.next_line() == "PING 3"
    assert isinstance(p.LineTooLongError("x"), ProtocolError)


def test_crlf_is_tolerated_and_non_ascii_rejected() -> None:
    reader = p.LineReader()
    reader.feed(b"PING 5\r\nPING \xc3\xa9\nPONG 6\n")
    assert p.decode(reader.next_line() or "") == p.Ping(5)
    with pytest.raises(p.MalformedLineError, match="ASCII"):
        reader.next_line()
    assert p.decode(reader.next_line() or "") == p.Pong(6)


@pytest.mark.parametrize("line, match", [
    ("", "empty"),
    ("HELLO", "fields"),
    ("FOO 1", "unknown verb"),
    ("PING", "fields"),
    ("PING 0", "outside"),
    ("PING 01", "integer"),
    ("PING -1", "integer"),
    ("PING 1 2", "fields"),
    ("PING  1", "fields"),
    ("PING 1 ", "fields"),
    ("ping 1", "unknown verb"),
    ("W 1 0.0 1 2 3 4 5 6", "fields"),
    ("W 1 inf 1 2 3 4 5 6 7", "finite decimal"),
    ("W 1 0.0 1,5 2 3 4 5 6 7", "finite decimal"),
    ("W 1 0.0 0x10 2 3 4 5 6 7", "finite decimal"),
    ("RESULT 1 won 0.1 0.1 1.0 3 fixed none", "outcome"),
    ("RESULT 1 success 0.1 0.1 1.0 3 broken none", "rot_damping"),
    ("RESULT 1 success 0.1 0.1 nan 3 fixed none", "finite decimal"),
    ("RESULT 1 success 0.1", "RESULT needs"),
    ("ERROR x bad_request", "integer"),
    ("PING 1\tx", "control"),
    ("ACCEPTED 2147483648 1", "outside"),
])
def test_malformed_lines_are_rejected_with_a_clear_error(line: str, match: str) -> None:
    with pytest.raises(p.MalformedLineError, match=match):
        p.decode(line)


def test_malformed_line_reports_the_request_id_when_readable() -> None:
    with pytest.raises(p.MalformedLineError) as info:
        p.decode("W 9 0.0 a b c d e f g")
    assert info.value.request_id == 9


# --- parameter validation on both ends ----------------------------------------------------------
@pytest.mark.parametrize("index, value", [
    (0, math.nan), (1, math.inf), (2, -100.0), (3, 4.99), (4, 200.5), (5, -math.inf),
    (6, 0.0), (7, 0.95), (0, 1000.01),
])
def test_invalid_parameter_set_cannot_be_serialised(index: int, value: float) -> None:
    values = list(VALID.as_tuple())
    values[index] = value
    with pytest.raises(ImpedanceError, match=PARAMETER_NAMES[index]):
        p.encode(p.RunTrial(1, 1, "square", 60.0, _unchecked(values)))


def test_run_encoder_checks_peg_timeout_and_type() -> None:
    with pytest.raises(ImpedanceError, match="peg"):
        p.encode(p.RunTrial(1, 1, "star", 60.0, VALID))
    with pytest.raises(ValueError, match="timeout"):
        p.encode(p.RunTrial(1, 1, "square", 0.0, VALID))
    with pytest.raises(ValueError, match="timeout"):
        p.encode(p.RunTrial(1, 1, "square", math.nan, VALID))
    with pytest.raises(ImpedanceError):
        p.encode(p.RunTrial(1, 1, "square", 60.0, VALID.as_tuple()))  # type: ignore[arg-type]


@pytest.mark.parametrize("values, match", [
    ("350 350 500 20 35 35 0.7 1.7", "zeta_r"),
    ("350 350 500 20 35 35 0.7 nan", "zeta_r"),
    ("350 350 20000 20 35 35 0.7 0.7", "k_z"),
    ("-350 350 500 20 35 35 0.7 0.7", "k_x"),
])
def test_decoder_rechecks_received_parameter_sets(values: str, match: str) -> None:
    with pytest.raises(p.InvalidParametersError, match=match) as info:
        p.decode(f"RUN 4 1 square 60.0 {values}")
    assert info.value.request_id == 4


def test_decoder_rechecks_peg_and_timeout() -> None:
    with pytest.raises(p.InvalidParametersError, match="peg"):
        p.decode("RUN 4 1 star 60.0 350 350 500 20 35 35 0.7 0.7")
    with pytest.raises(p.InvalidParametersError, match="timeout"):
        p.decode("RUN 4 1 square 7200 350 350 500 20 35 35 0.7 0.7")


def test_java_number_format_is_accepted() -> None:
    message = p.decode("W 3 1.0E-2 -1.5E1 0.0 NaN 1 2 3 -0.15")
    assert isinstance(message, p.Wrench)
    assert message.sample.t_s == 0.01 and message.sample.force[0] == -15.0
    assert math.isnan(message.sample.force[2])


def test_text_fields_are_sanitised_for_the_wire() -> None:
    assert p.sanitize_text("force\treached\n55 N é") == "force?reached?55 N ?"
    assert p.sanitize_token("insert force 55N") == "insert_force_55N"
    assert p.sanitize_token("") == "none"
    with pytest.raises(ValueError, match="printable"):
        p.encode(p.Error(1, "internal", "a\nb"))


# --- the shared secret --------------------------------------------------------------------------
SECRET = "a-Secret_of.length:24/+="


def test_hello_carries_the_secret_but_never_shows_it() -> None:
    hello = p.Hello(secret=SECRET)
    assert p.encode(hello) == f"HELLO pegimp {p.PROTOCOL_VERSION} {SECRET}\n".encode()
    assert p.decode(p.encode(hello)[:-1]) == hello
    assert SECRET not in repr(hello) and SECRET not in str(hello)
    with pytest.raises(p.SecretError) as info:
        p.encode(p.Hello(secret="short"))
    assert "short" not in str(info.value)


def test_secret_comes_from_a_file_then_the_environment(tmp_path) -> None:  # type: ignore[no-untyped-def]
    secret_file = tmp_path / "secret"
    secret_file.write_text(f"  {SECRET}  \nsecond line ignored\n", encoding="ascii")
    other = "other-secret-0123456789"
    assert p.load_secret(secret_file, environ={}) == SECRET
    assert p.load_secret(None, environ={p.SECRET_FILE_ENV: str(secret_file),
                                        p.SECRET_ENV: other}) == SECRET
    assert p.load_secret("", environ={p.SECRET_ENV: other}) == other


@pytest.mark.parametrize("environ, match", [
    ({}, "no Sunrise secret: set PEGIMP_SUNRISE_SECRET_FILE"),
    ({"PEGIMP_SUNRISE_SECRET": "   "}, "no Sunrise secret"),
    ({"PEGIMP_SUNRISE_SECRET": "tooshort"}, r"16 to 64 characters.*\(got 8 characters\)"),
    ({"PEGIMP_SUNRISE_SECRET": "has a space in it 0123"}, "16 to 64 characters"),
    ({"PEGIMP_SUNRISE_SECRET_FILE": "/nonexistent/secret"}, "cannot read the Sunrise secret file"),
])
def test_unusable_secret_fails_with_one_line_that_never_shows_the_value(
        environ: dict[str, str], match: str) -> None:
    with pytest.raises(p.SecretError, match=match) as info:
        p.load_secret(None, environ=environ)
    for value in environ.values():
        if value.strip() and not value.startswith("/"):
            assert value not in str(info.value)
    assert "\n" not in str(info.value)


def test_backend_without_a_secret_refuses_to_start(monkeypatch: pytest.MonkeyPatch) -> None:
    from pegimp_ros.robot.sunrise.backend import SunriseBackend

    monkeypatch.delenv(p.SECRET_ENV, raising=False)
    monkeypatch.delenv(p.SECRET_FILE_ENV, raising=False)
    with pytest.raises(p.SecretError, match="no Sunrise secret"):
        SunriseBackend(port=1)


def test_client_requests_are_the_only_lines_a_server_accepts() -> None:
    assert p.decode_request("PING 5") == p.Ping(5)
    for line, rid in (("W 1 0.0 0 0 0 0 0 0 0", 0), ("HELLO pegimp 2", 0), ("OK 3", 0),
                      ("PING 5\r", 0), ("RUN 7 1 square 60.0 1 2", 7), ("PING 5 6", 5)):
        with pytest.raises(p.MalformedLineError) as info:
            p.decode_request(line)
        assert not isinstance(info.value, p.InvalidParametersError)
        assert info.value.request_id == rid, line
