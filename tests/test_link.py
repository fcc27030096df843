"""The simulated link (app/link/model.py): delays, order, jitter, drops, settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from space_teleop.app.errors import AppError
from space_teleop.app.link.model import (
    MAX_DELAY_S,
    PRESET_NAMES,
    PRESETS,
    Channel,
    ChannelSettings,
    Link,
    LinkSettings,
    LinkSettingsError,
    preset,
)


def channel(delay_s: float = 0.0, jitter_s: float = 0.0, drop_rate: float = 0.0, seed: int = 0):
    return Channel(ChannelSettings(delay_s, jitter_s, drop_rate), np.random.default_rng(seed))


def test_delay_is_exact_and_nothing_arrives_early() -> None:
    ch = channel(0.3)
    for i in range(5):
        ch.send(0.1 * i, i)
    flight = ch.in_flight()
    assert [p.t_arrival_s for p in flight] == [0.1 * i + 0.3 for i in range(5)]
    assert [p.t_sent_s for p in flight] == [0.1 * i for i in range(5)]
    assert ch.deliver(0.3 - 1e-12) == []  # 1 ps early: nothing
    assert ch.deliver(0.3) == [0]
    assert ch.deliver(0.5) == [1, 2]  # 0.1·2 + 0.3 == 0.5 in floats: on time is delivered
    assert [p.message for p in ch.in_flight()] == [3, 4]
    assert ch.deliver(100.0) == [3, 4] and ch.in_flight() == []
    assert (ch.sent, ch.delivered, ch.dropped) == (5, 5, 0)


def test_zero_delay_delivers_at_the_send_time() -> None:
    ch = channel(0.0)
    ch.send(1.25, "a")
    assert ch.deliver(1.25) == ["a"]


def test_jitter_keeps_order_and_stays_within_its_bound() -> None:
    delay, jitter = 0.5, 0.2
    ch = channel(delay, jitter, seed=3)
    t_sent = np.cumsum(np.random.default_rng(1).uniform(0.0, 0.05, 2000))  # dense: overtaking
    for i, t in enumerate(t_sent):
        ch.send(float(t), i)
    flight = ch.in_flight()
    arrival = np.array([p.t_arrival_s for p in flight])
    extra = arrival - (t_sent + delay)
    assert extra.min() >= 0.0 and extra.max() <= jitter + 1e-12
    assert np.all(np.diff(arrival) >= 0.0)  # never overtaken
    held = np.sum(np.diff(arrival) == 0.0)  # the max() rule engaged: a late one held others
    assert held > 50
    out = []
    for t in np.arange(0.0, t_sent[-1] + 1.0, 0.01):
        out += ch.deliver(float(t))
    assert out == list(range(len(t_sent)))  # all, in send order


def test_jitter_is_uniform_over_its_range() -> None:
    """Sparse sends (the max() rule never binds): the extra latency is U[0, jitter]."""
    jitter, n = 0.2, 4000
    ch = channel(1.0, jitter, seed=11)
    for i in range(n):
        ch.send(float(i), i)  # 1 s apart > jitter
    extra = np.array([p.t_arrival_s - p.t_sent_s - 1.0 for p in ch.in_flight()])
    assert 0.0 <= extra.min() < 0.01 * jitter and 0.99 * jitter < extra.max() <= jitter
    # mean of U[0, j]: j/2, standard error j/sqrt(12 n); 5 standard errors
    assert abs(extra.mean() - jitter / 2) < 5 * jitter / math.sqrt(12 * n)


def test_drop_rate_matches_within_binomial_tolerance() -> None:
    n, p = 20000, 0.1
    ch = channel(0.2, drop_rate=p, seed=5)
    lost = sum(ch.send(i * 1e-3, i) is None for i in range(n))
    assert lost == ch.dropped
    sigma = math.sqrt(n * p * (1 - p))  # ≈ 42
    assert abs(lost - n * p) < 4 * sigma  # seeded: deterministic; 4σ if it were not
    kept = ch.deliver(1e9)
    assert len(kept) == n - lost and kept == sorted(kept)  # survivors in order


def test_drops_and_jitter_repeat_for_a_seed_and_differ_between_seeds() -> None:
    def run(seed: int):
        ch = channel(0.1, 0.05, 0.3, seed=seed)
        for i in range(500):
            ch.send(i * 0.01, i)
        return [(p.message, p.t_arrival_s) for p in ch.in_flight()]

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_link_directions_have_independent_streams() -> None:
    link = Link(LinkSettings.from_options(delay=1.0, jitter=0.1, drop_rate=0.5, seed=2))
    for i in range(200):
        link.uplink.send(i * 0.01, i)
        link.downlink.send(i * 0.01, i)
    up = [p.message for p in link.uplink.in_flight()]
    down = [p.message for p in link.downlink.in_flight()]
    assert up != down
    again = Link(LinkSettings.from_options(delay=1.0, jitter=0.1, drop_rate=0.5, seed=2))
    for i in range(200):
        again.uplink.send(i * 0.01, i)  # the downlink's use does not shift the uplink's draws
    assert [p.message for p in again.uplink.in_flight()] == up


def test_send_times_must_not_decrease() -> None:
    ch = channel(0.1)
    ch.send(1.0, "a")
    ch.send(1.0, "b")  # equal is fine
    with pytest.raises(LinkSettingsError, match="must not decrease"):
        ch.send(0.999, "c")
    with pytest.raises(LinkSettingsError, match="finite"):
        ch.send(math.nan, "d")


def test_clear_loses_what_is_in_flight() -> None:
    ch = channel(1.0)
    ch.send(0.0, 1)
    ch.send(0.5, 2)
    ch.clear()
    assert ch.in_flight() == [] and ch.deliver(10.0) == [] and ch.dropped == 2
    ch.send(0.6, 3)
    assert ch.deliver(1.6) == [3]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"delay_s": -0.1}, "delay"),
        ({"delay_s": MAX_DELAY_S + 0.01}, "delay"),
        ({"delay_s": math.nan}, "delay"),
        ({"delay_s": "soon"}, "delay"),
        ({"jitter_s": -1e-3}, "jitter"),
        ({"jitter_s": math.inf}, "jitter"),
        ({"drop_rate": 1.0}, "drop rate"),
        ({"drop_rate": -0.01}, "drop rate"),
        ({"drop_rate": None}, "drop rate"),
    ],
)
def test_channel_settings_out_of_range_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(LinkSettingsError, match=match) as info:
        ChannelSettings(**kwargs)
    assert isinstance(info.value, AppError) and isinstance(info.value, ValueError)


def test_channel_settings_bounds_are_inclusive() -> None:
    s = ChannelSettings(MAX_DELAY_S, MAX_DELAY_S, 0.999)
    assert (s.delay_s, s.jitter_s, s.drop_rate) == (10.0, 10.0, 0.999)
    assert ChannelSettings().ideal and not s.ideal


def test_options_map_to_one_way_delays() -> None:
    s = LinkSettings.from_options(delay=0.6)
    assert (s.up.delay_s, s.down.delay_s, s.round_trip_s) == (0.3, 0.3, 0.6)
    s = LinkSettings.from_options(delay_up=0.3, delay_down=0.2, jitter=0.01, drop_rate=0.1, seed=4)
    assert (s.up.delay_s, s.down.delay_s, s.seed) == (0.3, 0.2, 4)
    assert s.up.jitter_s == s.down.jitter_s == 0.01 and s.down.drop_rate == 0.1
    s = LinkSettings.from_options(delay_up=0.4)
    assert (s.up.delay_s, s.down.delay_s) == (0.4, 0.0)
    assert LinkSettings.from_options().ideal and LinkSettings().round_trip_s == 0.0
    s = LinkSettings.from_options(preset_name="ETS-VII (7 s)")
    assert (s.up.delay_s, s.down.delay_s) == (3.5, 3.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"delay": 0.6, "delay_up": 0.3}, "either --delay"),
        ({"preset_name": "ISS via TDRSS (1 s)", "delay": 1.0}, "preset or delays"),
        ({"preset_name": "Mars"}, "unknown link preset"),
        ({"delay": 20.5}, "round-trip delay"),
        ({"delay_down": 11.0}, "delay"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_conflicting_or_bad_options_are_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(LinkSettingsError, match=match):
        LinkSettings.from_options(**kwargs)


def test_presets_carry_their_round_trip_and_source() -> None:
    assert PRESET_NAMES == ("LEO via GEO relay (0.6 s)", "ISS via TDRSS (1 s)", "ETS-VII (7 s)")
    assert [p.round_trip_s for p in PRESETS] == [0.6, 1.0, 7.0]
    for p in PRESETS:
        assert f"({p.round_trip_s:g} s)" in p.name and len(p.source) > 20
        assert preset(p.name) is p
        s = LinkSettings.from_options(preset_name=p.name)
        assert s.round_trip_s == pytest.approx(p.round_trip_s, abs=1e-15)
    assert "Imaida" in preset("ETS-VII (7 s)").source


def test_command_line_options_give_the_link_settings() -> None:
    import argparse

    from space_teleop.app.link.options import add_link_options, link_settings

    parser = argparse.ArgumentParser()
    add_link_options(parser)
    assert link_settings(parser.parse_args([])) == LinkSettings()
    s = link_settings(parser.parse_args(["--delay", "1.0", "--jitter", "0.1", "--link-seed", "3"]))
    assert (s.up.delay_s, s.down.delay_s, s.up.jitter_s, s.seed) == (0.5, 0.5, 0.1, 3)
    s = link_settings(parser.parse_args(["--delay-up", "0.3", "--delay-down", "0.2"]))
    assert (s.up.delay_s, s.down.delay_s) == (0.3, 0.2)
    s = link_settings(parser.parse_args(["--link-preset", "ISS via TDRSS (1 s)"]))
    assert s.round_trip_s == 1.0
    with pytest.raises(LinkSettingsError, match="either --delay"):
        link_settings(parser.parse_args(["--delay", "1", "--delay-up", "0.2"]))
    with pytest.raises(LinkSettingsError, match="drop rate"):
        link_settings(parser.parse_args(["--drop-rate", "1"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["--delay", "nan"])
