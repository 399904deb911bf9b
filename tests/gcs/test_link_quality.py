"""gcs.link_quality: loss from sequence numbers (wrap, reordering, duplicates, silences), TIMESYNC round trips
matched to their own request, the radio's figures going stale, and the warnings before a link is lost."""

from __future__ import annotations

import random

import pytest

from gcs.link_quality import (
    FADE_MARGIN_WARN_DB,
    ByteRate,
    LinkQuality,
    RadioReading,
    RoundTrip,
    SequenceLoss,
    quality,
    sik_dbm,
)

FC = (1, 1)


def feed_all(loss: SequenceLoss, seqs: list[int], sender=FC, start=0.0, dt=0.01) -> float:
    t = start
    for seq in seqs:
        loss.feed(sender, seq % 256, t)
        t += dt
    return t


def test_no_loss_across_the_wrap():
    loss = SequenceLoss()
    t = feed_all(loss, list(range(200, 200 + 600)))  # wraps twice
    assert loss.percent(t) == 0.0 and loss.lost == 0 and loss.received == 600


def test_counts_gaps_across_the_wrap():
    loss = SequenceLoss()
    seqs = [s for s in range(250, 250 + 100) if s not in (254, 255, 256, 300)]  # 4 lost, two across the wrap
    t = feed_all(loss, seqs)
    assert loss.lost == 4 and loss.percent(t) == pytest.approx(4.0)


def test_a_late_frame_takes_back_its_loss_and_a_duplicate_counts_nothing():
    loss = SequenceLoss()
    t = feed_all(loss, [10, 11, 13, 12, 14, 14, 15])  # 12 comes after 13; 14 twice
    assert loss.lost == 0 and loss.received == 6
    assert loss.percent(t) == 0.0


def test_senders_are_counted_apart():
    loss = SequenceLoss()
    t = 0.0
    for i in range(100):  # two components interleaved, each numbering its own frames; the companion loses 1 in 10
        loss.feed((1, 1), (i + 37) % 256, t)
        if i % 10:
            loss.feed((1, 191), i % 256, t)
        t += 0.01
    assert (loss.received, loss.lost) == (190, 9)  # its first frame (i = 1) starts its count
    assert loss.percent(t) == pytest.approx(100 * 9 / 199)


def test_true_share_on_random_loss():
    rng = random.Random(4)
    sent = list(range(3000))
    kept = [s for s in sent if rng.random() > 0.25]
    loss = SequenceLoss(window_s=1000.0)
    t = feed_all(loss, kept)
    assert loss.percent(t) == pytest.approx(100.0 * (1 - len(kept) / len(sent)), abs=0.2)


def test_the_window_forgets_and_silence_is_unknown_not_zero():
    loss = SequenceLoss(window_s=5.0)
    feed_all(loss, [0, 5, 10], dt=0.1)  # 8 lost of 11
    assert loss.percent(0.3) == pytest.approx(800 / 11)
    t = feed_all(loss, list(range(11, 111)), start=1.0, dt=0.05)  # clean for 5 s
    assert loss.percent(t) < 5.0
    assert loss.percent(t + 10.0) is None  # nothing heard in the window: unknown


def test_after_a_silence_the_sender_starts_afresh():
    loss = SequenceLoss(gap_s=3.0)
    feed_all(loss, [0, 1, 2])
    loss.feed(FC, 200, 10.0)  # 10 s later: how many were lost cannot be told from 8 bits
    assert loss.lost == 0


def test_a_big_jump_after_a_short_silence_is_a_burst_not_a_reorder():
    loss = SequenceLoss(reorder_s=0.5)
    loss.feed(FC, 0, 0.0)
    loss.feed(FC, 200, 1.0)  # 199 lost in a 1 s burst
    assert loss.lost == 199


@pytest.mark.parametrize(("kwargs", "match"), [({"window_s": 0.5}, "window_s"), ({"reorder_s": 5.0}, "reorder_s")])
def test_bad_settings_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SequenceLoss(**kwargs)


def test_bad_seq_is_refused():
    with pytest.raises(ValueError, match="seq must be 0..255, got 256"):
        SequenceLoss().feed(FC, 256, 0.0)


def test_round_trip_times_each_answer_against_its_own_request():
    rtt = RoundTrip()
    rtt.sent(1, 0.0)
    rtt.sent(2, 1.0)
    assert rtt.answered(1, 1.3) == pytest.approx(1.3)  # a late answer to the first, after the second went out
    assert rtt.answered(2, 1.3) == pytest.approx(0.3)
    assert rtt.answered(2, 1.4) is None  # answered already
    assert rtt.answered(99, 1.4) is None  # another ground station's
    assert rtt.latency_ms(1.5) == pytest.approx(800.0)  # the median of 1.3 s and 0.3 s
    assert rtt.latency_ms(20.0) is None


def test_round_trip_forgets_requests_never_answered():
    rtt = RoundTrip(give_up_s=5.0, max_pending=4)
    for i in range(10):
        rtt.sent(i, float(i))
    assert rtt.answered(0, 10.0) is None and rtt.answered(9, 10.0) == pytest.approx(1.0)


def reading(rssi=200, remrssi=200, txbuf=100, noise=20, remnoise=20, at=0.0) -> RadioReading:
    return RadioReading(rssi, remrssi, txbuf, noise, remnoise, 0, at)


def test_quality_reports_the_radio_while_fresh():
    q = quality(SequenceLoss(), RoundTrip(), reading(rssi=120), 1.0)
    assert (q.rssi, q.txbuf, q.loss_percent, q.latency_ms) == (120, 100, None, None)
    stale = quality(SequenceLoss(), RoundTrip(), reading(rssi=120), 10.0)
    assert stale.rssi is None and stale.txbuf is None and stale.radio_age_s == pytest.approx(10.0)
    assert quality(SequenceLoss(), RoundTrip(), None, 1.0).to_dict()["remrssi"] is None


def test_no_warnings_on_a_good_link():
    assert LinkQuality(5.0, 300.0, rssi=200, remrssi=190, noise=20, remnoise=25, txbuf=90).warnings() == []


def test_warnings_before_the_link_is_lost():
    floor = 20 + round(FADE_MARGIN_WARN_DB * 1.9) - 2  # just under the margin
    q = LinkQuality(27.0, 2000.0, rssi=200, remrssi=floor, noise=20, remnoise=20, txbuf=12)
    text = " | ".join(q.warnings())
    assert "LINK POOR: 27 % of frames lost" in text
    assert "RADIO SIGNAL LOW at the boat: 19 dB over noise" in text
    assert "RADIO BUFFER FILLING: 12 % free" in text
    assert "LINK SLOW: round trip 2000 ms" in text
    assert "at the shore" not in text


def test_sik_units():
    assert sik_dbm(0) == -127.0 and sik_dbm(190) == pytest.approx(-27.0)


def test_byte_rate_over_the_window():
    rate = ByteRate(window_s=5.0)
    assert rate.per_s(0.0) is None
    for i in range(100):  # 1,000 bytes/s for 10 s
        rate.feed(100, i * 0.1)
    assert rate.per_s(9.95) == pytest.approx(1000.0, rel=0.15)
    assert rate.per_s(30.0) == 0.0  # nothing in the window: the link carries nothing now


def test_byte_rate_since_a_change_counts_only_what_came_after_it():
    """The stream governor measures a new plan from a little after it was sent: bytes from before do not count."""
    rate = ByteRate(window_s=10.0)
    for second in range(5):  # 1000 bytes/s before the change at t = 5.2
        rate.feed(1000, second + 0.5)
    for second in range(6, 9):  # 200 bytes/s after it
        rate.feed(200, second + 0.5)
    assert rate.per_s(9.0) == pytest.approx(5600 / 8.5)  # the window mixes both (since the first byte)
    assert rate.per_s_since(5.2, 9.0) == pytest.approx(600 / 3.0)  # seconds 6, 7, 8 only
    assert rate.per_s_since(5.2, 6.5) is None  # not a whole second of it yet
    assert rate.per_s_since(0.0, 30.0) == 0.0  # older than the window: nothing left in it
