"""Effort quality of the commanded effort per joint (issue 16): share of samples at the
effort limit, sign changes per second of swings above a tenth of the peak, share of the
effort's variance above the movement's bandwidth; analytic signals, then the analyzer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rehab_interfaces.msg import EffortCommand
from rehab_metrics.core.metrics import CHATTER_SATURATED, CHATTER_SIGN_CHANGES, effort_quality
from rehab_metrics.core.session import SessionAnalyzer
from tests.metrics.test_session import _stamp, state, target

RATE = 1000.0


def _t(seconds: float) -> np.ndarray:
    return np.arange(int(seconds * RATE)) / RATE


def test_smooth_sinusoid() -> None:
    """1.2 sin(2 pi 0.5 t) over 4 s against a 1.2 N*m limit: |sin| >= 0.99 a share
    1 - (2/pi) asin(0.99) of the time; zero crossings at 1, 2, 3 s over a 3.999 s span;
    all its variance at 0.5 Hz (below 10 Hz)."""
    t = _t(4.0)
    q = effort_quality(t, 1.2 * np.sin(2 * np.pi * 0.5 * t), limit=1.2)
    assert q.saturated_share == pytest.approx(1.0 - 2.0 / math.pi * math.asin(0.99), abs=2e-3)
    assert q.sign_changes_per_s == pytest.approx(3.0 / t[-1], rel=1e-12)
    assert q.hf_power_share == pytest.approx(0.0, abs=1e-12)
    assert q.peak == pytest.approx(1.2, rel=1e-9)


def test_hf_power_share_of_a_tremor() -> None:
    """sin(2 pi t) + 0.1 sin(2 pi 50 t) over whole periods: variances 1/2 and 0.005, so
    the share above 10 Hz is 0.005 / 0.505."""
    t = _t(2.0)
    u = np.sin(2 * np.pi * t) + 0.1 * np.sin(2 * np.pi * 50 * t)
    q = effort_quality(t, u, limit=math.nan, bandwidth=10.0)
    assert q.hf_power_share == pytest.approx(0.005 / 0.505, rel=1e-9)
    assert math.isnan(q.saturated_share)


def test_limit_cycle_at_the_limit_is_chatter() -> None:
    """+-limit on alternate ticks: every sample at the limit, a sign change every tick,
    all the variance at the Nyquist frequency."""
    t = _t(1.0)
    u = 1.2 * np.where(np.arange(t.size) % 2 == 0, 1.0, -1.0)
    q = effort_quality(t, u, limit=1.2)
    assert q.saturated_share == 1.0
    assert q.sign_changes_per_s == pytest.approx((t.size - 1) / t[-1])
    assert q.hf_power_share == pytest.approx(1.0)
    assert q.chatters
    assert q.sign_changes_per_s > CHATTER_SIGN_CHANGES and q.saturated_share > CHATTER_SATURATED


def test_small_swings_below_a_tenth_of_the_peak_are_not_sign_changes() -> None:
    """A 1 N*m hold with +-0.05 noise around zero between two holds of opposite sign:
    the noise is below a tenth of the peak, so only the one real reversal counts."""
    t = _t(2.0)
    u = np.where(t < 0.5, 1.0, np.where(t < 1.5, 0.05 * np.sin(2 * np.pi * 40 * t), -1.0))
    q = effort_quality(t, u, limit=10.0)
    assert q.sign_changes_per_s == pytest.approx(1.0 / t[-1])
    assert q.saturated_share == 0.0
    assert not q.chatters


def test_constant_effort_and_short_series() -> None:
    t = _t(1.0)
    q = effort_quality(t, np.full(t.size, 0.5), limit=1.0)
    assert q.hf_power_share == 0.0 and q.sign_changes_per_s == 0.0
    one = effort_quality(t[:1], np.ones(1), limit=1.0)
    assert math.isnan(one.sign_changes_per_s) and math.isnan(one.hf_power_share)


def _cmd(t: float, effort) -> EffortCommand:
    m = EffortCommand()
    _stamp(m, t)
    m.name = ['elbow']
    m.effort = [float(e) for e in effort]
    return m


def test_analyzer_reports_effort_quality_per_joint_live_and_offline_alike() -> None:
    """The elbow's 1.2 N*m limit (rehab_sim robot spec): a chattering command in trial 0,
    a smooth one in trial 1."""
    an = SessionAnalyzer()
    for k in range(2000):
        t = k / RATE
        trial = 0 if k < 1000 else 1
        u = 1.2 * (1 if k % 2 else -1) if trial == 0 else 0.6 * math.sin(2 * math.pi * t)
        an.feed('target', t, target(t, [0.5], trial=trial))
        an.feed('robot_state', t, state(t, [0.5]))
        an.feed('effort_command', t, _cmd(t, [u]))
    s = an.summary()
    chatter, smooth = (tr['metrics'] for tr in s['trials'])
    assert chatter['effort_saturated_share.elbow'] == 1.0
    assert chatter['effort_sign_changes_per_s.elbow'] == pytest.approx(999 / 0.999, rel=1e-9)
    assert chatter['effort_hf_power_share.elbow'] == pytest.approx(1.0)
    assert smooth['effort_saturated_share.elbow'] == 0.0
    # trial 1 starts at 1.0 s: crossings at 1.5 s; span 0.999 s
    assert smooth['effort_sign_changes_per_s.elbow'] == pytest.approx(1 / 0.999, rel=1e-9)
    assert smooth['effort_hf_power_share.elbow'] < 1e-3
    units = s['trials'][0]['units']
    assert units['effort_sign_changes_per_s.elbow'] == '1/s'
    assert units['effort_saturated_share.elbow'] == '1'
    assert s['input']['received']['effort_command'] == 2000
    assert s['effort_limits'] == {'elbow': 1.2}


def test_commands_arriving_behind_the_states_are_waited_for() -> None:
    """A reader that gets the effort commands 0.8 s of stamps behind the states and
    targets from 0.2 s on (a lagging DDS reader in a fast lock-step run) loses none of
    them: once the command stream has been seen, the analyzer waits for it as for the other
    per-tick streams."""
    an = SessionAnalyzer()
    lag, n = 800, 2000

    def command(k: int) -> None:
        tc = k / RATE
        an.feed('effort_command', tc, _cmd(tc, [0.6 * math.sin(2 * math.pi * tc)]))

    for k in range(n + lag):
        if k < n:
            t = k / RATE
            an.feed('target', t, target(t, [0.5]))
            an.feed('robot_state', t, state(t, [0.5]))
        if k < 200:
            command(k)                       # in step at first
        elif k >= lag + 200:
            command(k - lag)                 # then 0.8 s behind
    s = an.summary()
    assert s['input']['late'] == 0
    m = s['trials'][0]['metrics']
    # crossings at 0.5, 1.0 and 1.5 s over the 1.999 s of commands
    assert m['effort_sign_changes_per_s.elbow'] == pytest.approx(3 / 1.999, rel=1e-9)
