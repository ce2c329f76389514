"""The report's effort-quality table: per joint and scope, a chattering joint flagged."""

from __future__ import annotations

from rehab_metrics.core.report import chattering_joints, effort_quality_table, render_html


def _m(sat: float, flips: float, hf: float, joint: str = 'elbow') -> dict:
    return {f'effort_saturated_share.{joint}': sat,
            f'effort_sign_changes_per_s.{joint}': flips,
            f'effort_hf_power_share.{joint}': hf}


def test_a_limit_cycle_is_flagged_and_a_smooth_command_is_not() -> None:
    buzz = {**_m(0.81, 770.0, 0.9), **_m(0.0, 0.4, 0.001, 'wrist')}
    assert chattering_joints(buzz) == ['elbow']
    assert chattering_joints(_m(0.06, 1.0, 0.0)) == ['elbow']     # 6 % at the limit
    assert chattering_joints(_m(0.01, 21.0, 0.0)) == ['elbow']    # 21 sign changes/s
    assert chattering_joints(_m(0.05, 20.0, 0.0)) == []           # at the bounds: not yet
    assert chattering_joints(_m(None, None, None)) == []          # unknown: not flagged
    s = {'session': {'metrics': buzz, 'units': {}}, 'joints': ['elbow', 'wrist'],
         'trials': [{'index': 0, 'metrics': _m(0.0, 0.5, 0.0), 'units': {}}]}
    table = effort_quality_table(s)
    rows = table.split('<tr>')[2:]
    assert len(rows) == 3
    assert 'session' in rows[0] and '81' in rows[0] and '770' in rows[0] and 'chatters' in rows[0]
    assert 'wrist' in rows[1] and 'smooth' in rows[1]
    assert 'trial 0' in rows[2] and 'smooth' in rows[2]
    page = render_html([s], [])
    assert 'The commanded effort chatters on elbow' in page
    assert '<h3>Effort quality</h3>' in page


def test_without_effort_commands_the_table_says_so() -> None:
    s = {'session': {'metrics': {}, 'units': {}}, 'trials': []}
    assert 'No effort_command recorded' in effort_quality_table(s)
