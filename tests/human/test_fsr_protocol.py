"""The FSR serial line protocol: format/parse round trip, every rejection reason, stream splitting and seq gaps."""
import numpy as np
import pytest

from reforce_core.human.fsr_protocol import (
    MAX_LINE_BYTES,
    FsrProtocolError,
    FsrSample,
    FsrStreamDecoder,
    checksum,
    format_fsr_line,
    parse_fsr_line,
)


def test_the_documented_example():
    line = format_fsr_line(7, [0, 12, 4095, 300, 1])
    assert line == b"F,7,0,12,4095,300,1*48\n"
    assert checksum(b"F,7,0,12,4095,300,1") == 0x48
    seq, counts = parse_fsr_line(line, 5)
    assert seq == 7 and counts.tolist() == [0, 12, 4095, 300, 1] and counts.dtype == np.int64


def test_round_trip_random_samples_any_finger_count():
    rng = np.random.default_rng(1)
    for n in (1, 2, 5, 7):
        for _ in range(50):
            seq, counts = int(rng.integers(0, 2**32)), rng.integers(0, 4096, size=n)
            got_seq, got = parse_fsr_line(format_fsr_line(seq, counts), n)
            assert got_seq == seq and got.tolist() == counts.tolist()


def test_line_ends_and_lower_case_checksum_are_tolerated():
    line = format_fsr_line(3, [1, 2, 3, 4, 5])
    assert parse_fsr_line(line.rstrip(b"\n"), 5)[0] == 3
    assert parse_fsr_line(line.replace(b"\n", b"\r\n"), 5)[0] == 3
    body, _, xx = line.rstrip(b"\n").partition(b"*")
    assert parse_fsr_line(body + b"*" + xx.lower(), 5)[0] == 3


@pytest.mark.parametrize("line, reason", [
    (b"garbage\n", "malformed"),
    (b"\xff\xfe\x00F,1,2*00\n", "malformed"),
    (b"F,1,2,3,4,5,6\n", "malformed"),  # no checksum
    (b"F,1,-2,3,4,5,6*00\n", "malformed"),  # a sign
    (b"F,1,2, 3,4,5,6*00\n", "malformed"),  # a space
    (b"X,1,2,3,4,5,6*00\n", "malformed"),
    (b"F,1,2,3,4,5,6*GG\n", "malformed"),
    (b"1,2,3,4,5,6*30\n", "malformed"),  # the tail of a line cut in half
    (b"F,1,2,3,4,5,6*00\n", "bad_checksum"),
    (format_fsr_line(1, [2, 3, 4, 5]), "wrong_size"),
    (format_fsr_line(1, [2, 3, 4, 5, 6, 7]), "wrong_size"),
    (b"F,1," + b"9" * 200 + b"*00\n", "too_long"),
])
def test_bad_lines_are_refused_with_their_reason(line, reason):
    with pytest.raises(FsrProtocolError) as err:
        parse_fsr_line(line, 5)
    assert err.value.reason == reason, str(err.value)


def _with_checksum(body: bytes) -> bytes:
    return body + b"*%02X\n" % checksum(body)


def test_out_of_range_values_are_refused():
    for body in (b"F,1,2,3,4096,5,6", b"F,4294967296,2,3,4,5,6"):
        with pytest.raises(FsrProtocolError) as err:
            parse_fsr_line(_with_checksum(body), 5)
        assert err.value.reason == "out_of_range"


def test_format_refuses_what_the_protocol_cannot_carry():
    for seq, counts in ((-1, [1]), (2**32, [1]), (0, [4096]), (0, [-1]), (0, [])):
        with pytest.raises(ValueError):
            format_fsr_line(seq, counts)


def test_decoder_reassembles_any_split_and_counts_seq_gaps():
    lines = [format_fsr_line(seq, [seq % 4096] * 5) for seq in (10, 11, 12, 15, 16)]
    stream = b"".join(lines)
    for split in (1, 3, 7, len(stream)):
        decoder = FsrStreamDecoder(5)
        out = []
        for start in range(0, len(stream), split):
            out += decoder.feed(stream[start:start + split])
        assert all(isinstance(item, FsrSample) for item in out)
        assert [s.seq for s in out] == [10, 11, 12, 15, 16]
        assert [s.lost for s in out] == [0, 0, 0, 2, 0] and decoder.lost_samples == 2


def test_decoder_reports_garbage_and_keeps_going():
    decoder = FsrStreamDecoder(5)
    good = format_fsr_line(1, [1, 2, 3, 4, 5])
    bad_checksum = good.replace(b"*", b"*F").replace(b"*F", b"*", 1)[:-4] + b"*00\n"
    stream = b"1,2,3*44\n" + b"\x00" * 500 + b"\n" + bad_checksum + b"\n\n" + good + b"F,2,1,2"
    out = decoder.feed(stream)
    reasons = [item.reason if isinstance(item, FsrProtocolError) else "sample" for item in out]
    assert reasons == ["malformed", "too_long", "bad_checksum", "sample"]
    assert decoder.feed(b",3,4,5") == []  # a partial line waits for its end
    tail = format_fsr_line(2, [1, 2, 3, 4, 5])[len(b"F,2,1,2,3,4,5"):]
    (sample,) = decoder.feed(tail)
    assert sample.seq == 2 and sample.counts.tolist() == [1, 2, 3, 4, 5]


def test_a_restarted_device_or_a_repeated_seq_is_not_a_loss():
    decoder = FsrStreamDecoder(1)
    out = decoder.feed(b"".join(format_fsr_line(s, [0]) for s in (1000, 0, 0, 5, 2**32 - 1, 0)))
    # restart to 0, a repeat, a gap of 4, a jump too large to be a loss, then the uint32 wrap
    assert [s.lost for s in out] == [0, 0, 0, 4, 0, 0]


def test_reset_forgets_partial_lines():
    decoder = FsrStreamDecoder(5)
    decoder.feed(b"F,1,2,3")
    decoder.reset()
    (sample,) = decoder.feed(format_fsr_line(9, [5, 4, 3, 2, 1]))
    assert sample.seq == 9
    assert MAX_LINE_BYTES >= len(format_fsr_line(2**32 - 1, [4095] * 5))
