"""Virtual patient core: behaviour against analytic answers on a plain-numpy elbow plant.

The plant is the seed 000 elbow (SPEC section 1.1) with the patient's own forearm lumped in:
``I q'' + b q' + G l sin q = tau_patient + tau_robot`` with l = 0.15 m, G = 1.5 N,
I = 0.05 kg*m^2, b = 0.1 N*m*s/rad, integrated semi-implicitly at 500 Hz. The target is the
seed 000 rehabilitation sinusoid (SPEC section 3, erratum E1) with theta_ach = 2.09 rad and
T_c = 20 s, mirrored back down over a second T_c so that flexion and extension both occur.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rehab_sim.core.patient import (
    LimbModel,
    PatientError,
    PatientProfile,
    VirtualPatient,
    list_profiles,
    load_profile,
    population,
    subject,
    trait_changes,
)

I_ELBOW = 0.05          # kg*m^2
B_ELBOW = 0.1           # N*m*s/rad
GL_ELBOW = 1.5 * 0.15   # N*m (G = 1.5 N, l = 0.15 m)
THETA_ACH = 2.09        # rad
T_C = 20.0              # s
DT = 0.002              # s
ELBOW = LimbModel(inertia=(I_ELBOW,), viscosity=(B_ELBOW,), gravity=(GL_ELBOW,),
                  joint_range=((0.0, THETA_ACH),))

Robot = Callable[[np.ndarray, np.ndarray, float, float], np.ndarray]


def rehab_sinusoid(t: float) -> tuple[float, float, float]:
    """theta_d = theta_ach/2 (1 + sin(pi t/T_c - pi/2)) up to T_c, mirrored down to 2 T_c."""
    if t >= 2.0 * T_C:
        return 0.0, 0.0, 0.0
    w = math.pi / T_C
    return (0.5 * THETA_ACH * (1.0 - math.cos(w * t)), 0.5 * THETA_ACH * w * math.sin(w * t),
            0.5 * THETA_ACH * w * w * math.cos(w * t))


def run_elbow(profile: PatientProfile, seconds: float = 2.0 * T_C, seed: int = 7,
              robot: Robot | None = None, q0: float = 0.0,
              target: Callable[[float], tuple[float, float, float]] = rehab_sinusoid,
              ) -> dict[str, np.ndarray]:
    """Close the loop patient + optional robot + plant; return time series."""
    patient = VirtualPatient(profile, 1, DT, seed, ['revolute'], [1.0], ELBOW)
    n = int(round(seconds / DT))
    q, qd = q0, 0.0
    pos, vel, x_d, v_d, a_d = (np.zeros(1) for _ in range(5))   # reused, updated in place
    zero = np.zeros(1)
    log = {k: np.zeros(n) for k in ('t', 'q', 'qd', 'q_d', 'v_d', 'vol', 'slack', 'robot')}
    for k in range(n):
        t = k * DT
        x_d[0], v_d[0], a_d[0] = target(t)
        pos[0], vel[0] = q, qd
        tau_r = zero if robot is None else robot(pos, vel, x_d[0], v_d[0])
        tau_p = patient.step(t, pos, vel, x_d, v_d, a_d, tau_r)
        qdd = (tau_p[0] + tau_r[0] - B_ELBOW * qd - GL_ELBOW * math.sin(q)) / I_ELBOW
        qd += DT * qdd
        q += DT * qd
        log['t'][k], log['q'][k], log['qd'][k] = t, q, qd
        log['q_d'][k], log['v_d'][k], log['robot'][k] = x_d[0], v_d[0], tau_r[0]
        log['vol'][k], log['slack'][k] = patient.voluntary_effort[0], patient.slacking[0]
    return log


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def stiff_pd(q: np.ndarray, qd: np.ndarray, x: float, v: float) -> np.ndarray:
    """A stiff assisting position controller on the (undelayed) target, N*m."""
    return np.array([20.0 * (x - q[0]) + 2.0 * (v - qd[0])])


# --------------------------------------------------------------------------------------------
# Following (seed 000 section 3.3: "follows" vs "relaxed")
# --------------------------------------------------------------------------------------------

def test_healthy_follows_the_rehab_sinusoid() -> None:
    log = run_elbow(load_profile('healthy'))
    err = log['q'] - log['q_d']
    # Bound: the 0.15 s reaction delay alone costs delay x peak speed
    # = 0.15 s x (pi/T_c)(theta_ach/2) = 0.025 rad; allow twice that for the PD residual.
    assert rms(err) < 0.05
    assert np.max(log['q']) > 0.95 * THETA_ACH


def test_relaxed_does_not_follow_and_hangs_under_gravity() -> None:
    relaxed = load_profile('relaxed')
    log = run_elbow(relaxed)
    assert np.all(log['vol'] == 0.0)
    assert np.max(np.abs(log['q'])) < 0.05          # stays at the rest posture
    assert rms(log['q'] - log['q_d']) > 1.0         # so it does not follow at all
    # Released at 1.2 rad with the target there, it sinks under gravity to the bottom
    # (tone and gravity both pull to q = 0), whereas the healthy subject holds the pose.
    hold = run_elbow(relaxed, seconds=5.0, q0=1.2, target=lambda t: (1.2, 0.0, 0.0))
    assert abs(hold['q'][-1]) < 0.1
    held = run_elbow(load_profile('healthy'), seconds=5.0, q0=1.2,
                     target=lambda t: (1.2, 0.0, 0.0))
    assert abs(held['q'][-1] - 1.2) < 0.03


# --------------------------------------------------------------------------------------------
# Direction-specific weakness (seed 003 ch. 3)
# --------------------------------------------------------------------------------------------

def _phase_errors(log: dict[str, np.ndarray]) -> tuple[float, float]:
    err = log['q'] - log['q_d']
    flexing, extending = log['v_d'] > 0.02, log['v_d'] < -0.02
    return rms(err[flexing]), rms(err[extending])


def test_flexion_weak_lags_in_flexion_only() -> None:
    flex, ext = _phase_errors(run_elbow(load_profile('flexion_weak')))
    assert flex > 4.0 * ext
    assert ext < 0.1                                 # extension is about as good as healthy


def test_extension_weak_lags_in_extension_only() -> None:
    flex, ext = _phase_errors(run_elbow(load_profile('extension_weak')))
    assert ext > 4.0 * flex
    assert flex < 0.1


def test_direction_specific_strength_limits() -> None:
    """Blocked isometric push: the output saturates at strength x direction gain x maximum."""
    prof = load_profile('severe', {'kp': [1e3], 'kd': [0.0], 'noise_variance': 0.0,
                                   'tremor_amplitude': 0.0, 'impairment_centre': []})
    patient = VirtualPatient(prof, 1, DT, 0, ['revolute'], [1.0], ELBOW)
    z = np.zeros(1)
    q = np.array([1.0])
    for _ in range(10):
        patient.step(0.0, q, z, q + 1.0, z, z, z)
    healthy_max = 45.0   # the revolute default of LimbModel (ELBOW does not set it)
    assert patient.voluntary_effort[0] == pytest.approx(0.25 * 0.6 * healthy_max, rel=1e-6)
    patient.reset()
    for _ in range(10):
        patient.step(0.0, q, z, q - 1.0, z, z, z)
    assert patient.voluntary_effort[0] == pytest.approx(-0.25 * 0.35 * healthy_max, rel=1e-6)
    # Flexion sign -1 (positive joint motion is extension): the limits swap.
    mirrored = VirtualPatient(prof, 1, DT, 0, ['revolute'], [-1.0], ELBOW)
    for _ in range(10):
        mirrored.step(0.0, q, z, q + 1.0, z, z, z)
    assert mirrored.voluntary_effort[0] == pytest.approx(0.25 * 0.35 * healthy_max, rel=1e-6)


# --------------------------------------------------------------------------------------------
# Impairment map (seed 003 section 5.2.3)
# --------------------------------------------------------------------------------------------

def test_impairment_weight_over_the_region() -> None:
    prof = load_profile('severe', {'noise_variance': 0.0, 'tremor_amplitude': 0.0})
    z = np.zeros(1)

    def blocked_effort(q_rom: float) -> tuple[float, float]:
        patient = VirtualPatient(prof, 1, DT, 0, ['revolute'], [1.0], ELBOW)
        q = np.array([q_rom * THETA_ACH])
        patient.step(0.0, q, z, q + 0.2, z, z, z)
        return float(patient.voluntary_effort[0]), float(patient.impairment_weight[0])

    centre = prof.impairment_centre[0]
    e_in, w_in = blocked_effort(centre)
    e_out, w_out = blocked_effort(centre - prof.impairment_radius - 0.01)
    assert w_in == pytest.approx(0.1)               # seed 003: weight down to 0.1
    assert w_out == 1.0
    # The whole motor output (feed-forward of gravity and learned tone + PD) is scaled by w.
    patient = VirtualPatient(prof, 1, DT, 0, ['revolute'], [1.0], ELBOW)
    k_tone = prof.tone_stiffness
    ff = prof.feedforward_fraction
    for q_rom, e, w in ((centre, e_in, w_in), (centre - prof.impairment_radius - 0.01, e_out,
                                               w_out)):
        q = q_rom * THETA_ACH
        kp = patient.gains[0][0]
        g = 0.5 * (prof.flexion_gain + prof.extension_gain)   # target at rest: blend 50/50
        expected = w * g * (ff * (GL_ELBOW * math.sin(q) + k_tone * q) + kp * 0.2)
        assert e == pytest.approx(expected, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Slacking, fatigue, spasticity
# --------------------------------------------------------------------------------------------

def test_slacking_lowers_voluntary_effort_under_a_stiff_assisting_controller() -> None:
    moderate = load_profile('moderate')
    no_slack = load_profile('moderate', {'slacking_rate': 0.0})
    alone = run_elbow(moderate)
    helped = run_elbow(moderate, robot=stiff_pd)
    helped_no_slack = run_elbow(no_slack, robot=stiff_pd)
    late = slice(len(alone['t']) // 2, None)
    e_alone = float(np.mean(np.abs(alone['vol'][late])))
    e_helped = float(np.mean(np.abs(helped['vol'][late])))
    e_control = float(np.mean(np.abs(helped_no_slack['vol'][late])))
    assert e_helped < 0.75 * e_control               # slacking itself, same controller
    assert e_helped < 0.5 * e_alone
    assert np.min(helped['slack']) < 0.7
    assert np.min(alone['slack']) > 0.999            # nobody assists: no slacking
    assert np.all(helped_no_slack['slack'] == 1.0)


def test_slacking_is_first_order_and_recovers() -> None:
    prof = load_profile('moderate', {'noise_variance': 0.0, 'tremor_amplitude': 0.0,
                                     'impairment_centre': []})
    dt = 0.01
    patient = VirtualPatient(prof, 1, dt, 0, ['revolute'], [1.0], ELBOW)
    q, z = np.array([0.5]), np.zeros(1)
    big = np.array([100.0])     # robot pushes hard the way the person wants (flexion)
    t = 0.0
    for _ in range(int(60.0 / dt)):
        patient.step(t, q, z, q + 0.3, z, z, big)
        t += dt
    assert patient.slacking[0] == pytest.approx(prof.slacking_floor, abs=0.02)
    for _ in range(int(round(prof.slacking_recovery_time / dt))):
        patient.step(t, q, z, q + 0.3, z, z, z)
        t += dt
    # One recovery time constant: 1 - 1/e of the way back up.
    expected = 1.0 - (1.0 - prof.slacking_floor) * math.exp(-1.0)
    assert patient.slacking[0] == pytest.approx(expected, abs=0.03)
    # A robot pushing against the person is not assistance.
    patient.reset()
    for _ in range(int(10.0 / dt)):
        patient.step(0.0, q, z, q + 0.3, z, z, -big)
    assert patient.slacking[0] == 1.0


def _blocked_session_peaks(profile: PatientProfile, minutes: float) -> tuple[float, float]:
    """Blocked-note style session: limb held, target flexes by 1 rad for 2 s every 10 s."""
    dt = 0.1
    patient = VirtualPatient(profile, 1, dt, 3, ['revolute'], [1.0], ELBOW)
    q, z = np.array([0.3]), np.zeros(1)
    n = int(minutes * 60.0 / dt)
    peaks = np.zeros(n)
    for k in range(n):
        t = k * dt
        x = 1.3 if (t % 10.0) < 2.0 else 0.3
        patient.step(t, q, z, np.array([x]), z, z, z)
        peaks[k] = patient.voluntary_effort[0]
    per_min = int(60.0 / dt)
    return float(np.max(peaks[:per_min])), float(np.max(peaks[-per_min:]))


def test_fatigue_lowers_peak_effort_late_in_a_long_session() -> None:
    prof = load_profile('moderate', {'impairment_centre': []})
    early, late = _blocked_session_peaks(prof, 30.0)
    # Analytic: floor + (1 - floor) exp(-t/tau) at t ~ 29.5 min vs ~ 0.
    t_late = 29.0 * 60.0 + 2.0
    expected = prof.fatigue_floor + (1.0 - prof.fatigue_floor) * math.exp(
        -t_late / prof.fatigue_time_constant)
    assert late / early == pytest.approx(expected, rel=0.03)
    assert late < 0.8 * early
    fresh = load_profile('moderate', {'impairment_centre': [],
                                      'fatigue_time_constant': math.inf})
    e2, l2 = _blocked_session_peaks(fresh, 30.0)
    assert l2 / e2 == pytest.approx(1.0, abs=0.01)


def _resistance(profile: PatientProfile, speed: float) -> float:
    """Passive resistance to an imposed movement at ``speed`` (rad/s, > 0 = flexing) at rest."""
    patient = VirtualPatient(profile, 1, DT, 0, ['revolute'], [1.0], ELBOW)
    q, z = np.zeros(1), np.zeros(1)    # at the rest posture tone stiffness adds nothing
    patient.step(0.0, q, np.array([speed]), q, z, z, z)
    return float(-math.copysign(1.0, speed) * patient.passive_effort[0])


def test_spastic_resists_fast_passive_movement_more_than_slow() -> None:
    spastic, healthy = load_profile('spastic'), load_profile('healthy')
    slow, fast = 0.2, 2.0          # rad/s, below and well above the 0.3 rad/s threshold
    r_slow, r_fast = _resistance(spastic, -slow), _resistance(spastic, -fast)
    assert r_slow > 0.0 and r_fast > 0.0             # resists, in both cases
    # Below threshold only viscous tone acts (linear in speed); above, the stretch reflex adds.
    assert r_slow == pytest.approx(spastic.tone_damping * slow, rel=1e-9)
    assert r_fast / fast > 10.0 * (r_slow / slow)
    assert r_fast == pytest.approx(spastic.tone_damping * fast + spastic.spasticity_flexors
                                   * (fast - spastic.spasticity_threshold), rel=1e-9)
    # Healthy tone is nearly purely viscous: resistance per rad/s does not depend on speed.
    h_slow, h_fast = _resistance(healthy, -slow), _resistance(healthy, -fast)
    assert h_fast / fast == pytest.approx(h_slow / slow, rel=1e-9)
    # Direction-aware: spastic flexors resist extension more than extensors resist flexion.
    assert _resistance(spastic, -fast) > 2.0 * _resistance(spastic, fast)


def test_spasticity_slows_a_fast_passive_movement_on_the_plant() -> None:
    """A relaxed spastic limb driven by a torque pulse extends slower than a healthy one."""
    def pulse(q: np.ndarray, qd: np.ndarray, x: float, v: float) -> np.ndarray:
        return np.array([-3.0 if q[0] > 0.3 else 0.0])

    def target(t: float) -> tuple[float, float, float]:
        return 1.5, 0.0, 0.0

    passive = {'voluntary': False, 'tremor_amplitude': 0.0}
    spas = run_elbow(load_profile('spastic', passive), seconds=1.0, q0=1.5, robot=pulse,
                     target=target)
    heal = run_elbow(load_profile('healthy', passive), seconds=1.0, q0=1.5, robot=pulse,
                     target=target)
    assert np.min(spas['qd']) > 0.5 * np.min(heal['qd'])   # peak extension speed much lower


# --------------------------------------------------------------------------------------------
# Reaction delay, noise, tremor
# --------------------------------------------------------------------------------------------

def test_reaction_delay_holds_the_target_back() -> None:
    prof = load_profile('healthy', {'noise_variance': 0.0, 'tremor_amplitude': 0.0,
                                    'reaction_delay': 0.2})
    patient = VirtualPatient(prof, 1, 0.001, 0, ['revolute'], [1.0], ELBOW)
    assert patient.delay_steps == 200
    z, q = np.zeros(1), np.zeros(1)
    out = []
    for k in range(600):
        x = 0.5 if k >= 100 else 0.0
        patient.step(k * 0.001, q, z, np.array([x]), z, z, z)
        out.append(patient.voluntary_effort[0])
    effort = np.array(out)
    assert np.all(effort[:300] == effort[0])        # target stepped at k = 100, seen at 300
    assert effort[300] > effort[0] + 0.5 * patient.gains[0][0] * 0.5


def test_band_limited_noise_has_the_profile_variance() -> None:
    prof = load_profile('mild', {'tremor_amplitude': 0.0, 'noise_bandwidth': 5.0})
    dt = 0.001
    patient = VirtualPatient(prof, 1, dt, 11, ['revolute'], [1.0], ELBOW)
    z = np.zeros(1)
    samples = np.zeros(30_000)
    for k in range(samples.size):
        patient.step(k * dt, z, z, z, z, z, z)
        samples[k] = patient.involuntary_effort[0]
    assert np.var(samples) == pytest.approx(0.001, rel=0.2)      # seed 003: 0.001 N*m^2
    lag1 = np.corrcoef(samples[:-1], samples[1:])[0, 1]
    assert lag1 == pytest.approx(math.exp(-2.0 * math.pi * 5.0 * dt), abs=0.01)


def test_tremor_at_the_profile_frequency() -> None:
    prof = load_profile('moderate', {'noise_variance': 0.0, 'tremor_amplitude': 0.05})
    dt = 0.002
    patient = VirtualPatient(prof, 1, dt, 0, ['revolute'], [1.0], ELBOW)
    z = np.zeros(1)
    trem = np.zeros(5000)
    for k in range(trem.size):
        patient.step(k * dt, z, z, z, z, z, z)
        trem[k] = patient.involuntary_effort[0]
    spectrum = np.abs(np.fft.rfft(trem))
    freqs = np.fft.rfftfreq(trem.size, dt)
    assert freqs[np.argmax(spectrum)] == pytest.approx(prof.tremor_frequency, abs=0.2)
    assert np.max(np.abs(trem)) == pytest.approx(0.05, rel=0.01)


# --------------------------------------------------------------------------------------------
# FINGER individuation (seed 003 ch. 2 blocked notes)
# --------------------------------------------------------------------------------------------

def _individuation(profile: PatientProfile, mover: int) -> float:
    """Blocked single-finger note: both fingers held at 0, one finger's target flexes."""
    prof = PatientProfile(**{**profile.__dict__, 'noise_variance': 0.0,
                             'tremor_amplitude': 0.0, 'impairment_centre': ()})
    patient = VirtualPatient(prof, 2, 0.001, 0, ['prismatic', 'prismatic'], [1.0, 1.0])
    z = np.zeros(2)
    target = np.zeros(2)
    target[mover] = 0.06
    for k in range(400):
        patient.step(k * 0.001, z, z, target, z, z, z)
    f = patient.voluntary_effort / patient.isometric_max_flexion
    return float(f[1 - mover] / f[mover])


def test_finger_individuation_coupling() -> None:
    ratios = {}
    for name in ('healthy', 'moderate', 'severe'):
        prof = load_profile(name)
        index, middle = _individuation(prof, 0), _individuation(prof, 1)
        assert index == pytest.approx(prof.individuation_coupling, rel=1e-9)
        assert middle == pytest.approx(prof.individuation_coupling
                                       * prof.middle_coupling_factor, rel=1e-9)
        assert index < middle                        # seed 003 Fig. 2.15
        ratios[name] = index
    assert ratios['healthy'] < ratios['moderate'] < ratios['severe']   # Fig. 2.16
    # Not a finger robot: no leak between two revolute joints.
    prof = load_profile('severe')
    arm = VirtualPatient(prof, 2, 0.001, 0, ['revolute', 'revolute'], [1.0, 1.0])
    assert np.array_equal(arm.coupling_matrix, np.eye(2))


# --------------------------------------------------------------------------------------------
# Determinism and population
# --------------------------------------------------------------------------------------------

def _sequence(profile: PatientProfile, seed: int, steps: int = 2000) -> np.ndarray:
    patient = VirtualPatient(profile, 2, 0.001, seed, ['revolute', 'revolute'], [1.0, -1.0])
    rng = np.random.default_rng(0)
    out = np.zeros((steps, 2))
    for k in range(steps):
        q, qd, x = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
        out[k] = patient.step(k * 0.001, q, qd, x, qd, qd, rng.normal(size=2))
    return out


def test_same_seed_gives_bit_identical_effort() -> None:
    prof = load_profile('moderate')
    a, b = _sequence(prof, 5), _sequence(prof, 5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _sequence(prof, 6))
    # reset() replays the session exactly.
    patient = VirtualPatient(prof, 1, DT, 9, ['revolute'], [1.0], ELBOW)
    z, x = np.zeros(1), np.array([0.4])
    first = [patient.step(k * DT, z, z, x, z, z, z).copy() for k in range(500)]
    patient.reset()
    second = [patient.step(k * DT, z, z, x, z, z, z).copy() for k in range(500)]
    assert np.array_equal(np.array(first), np.array(second))


def test_population_is_seeded_distinct_and_plausible() -> None:
    base = load_profile('moderate')
    subjects = population(base, 10, seed=42)
    assert len(subjects) == 10
    assert len({s.name for s in subjects}) == 10
    assert len({(s.strength, s.reaction_delay, s.feedback_stiffness) for s in subjects}) == 10
    assert population(base, 10, seed=42) == subjects
    assert population(base, 10, seed=43) != subjects
    # Different subjects produce different behaviour on the same task and patient seed.
    runs = [_sequence(s, 1, steps=200) for s in subjects[:3]]
    assert not np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[1], runs[2])
    # Plausible spread: strength CV ~ 25 % around the profile, delays > 80 ms, all valid.
    many = population(base, 400, seed=1)
    strength = np.array([s.strength for s in many])
    assert np.median(strength) == pytest.approx(base.strength, rel=0.1)
    assert 0.15 < np.std(strength) / np.mean(strength) < 0.35
    assert min(s.reaction_delay for s in many) >= 0.08
    assert all(0.1 <= s.impairment_min_weight <= 1.0 for s in many)
    assert all(s.voluntary is False for s in population(load_profile('relaxed'), 5, 0))
    # Healthy subjects keep "no impaired region" (weight exactly 1).
    assert all(s.impairment_min_weight == 1.0
               for s in population(load_profile('healthy'), 20, 0))


def test_subject_k_is_the_same_person_whatever_the_population_size() -> None:
    base = load_profile('healthy')
    ninth = subject(base, 8, seed=200)
    assert ninth == population(base, 9, seed=200)[8] == population(base, 30, seed=200)[8]
    assert ninth.name == 'healthy_s08'
    changes = trait_changes(base, ninth)
    assert 'name' not in changes and changes['strength'] == ninth.strength
    assert set(changes) >= {'strength', 'feedback_stiffness', 'reaction_delay'}
    assert trait_changes(base, base) == {}
    with pytest.raises(PatientError, match='subject index must be >= 0'):
        subject(base, -1, seed=0)


def test_healthy_population_follows_consistently() -> None:
    """Seed 000 section 4.2: healthy subjects' tracking is consistent (small spread)."""
    errors = [rms((lambda log: log['q'] - log['q_d'])(run_elbow(s, seconds=T_C, seed=i)))
              for i, s in enumerate(population(load_profile('healthy'), 3, seed=0))]
    assert max(errors) < 0.06


# --------------------------------------------------------------------------------------------
# Profiles and bad input
# --------------------------------------------------------------------------------------------

def test_packaged_profiles() -> None:
    names = list_profiles()
    for required in ('healthy', 'relaxed', 'mild', 'moderate', 'severe', 'flexion_weak',
                     'extension_weak', 'spastic'):
        assert required in names
    for name in names:
        prof = load_profile(name)
        assert prof.name == name and prof.description
    # Graded severity is monotone in the parameters that define it.
    grades = [load_profile(n) for n in ('healthy', 'mild', 'moderate', 'severe')]
    assert [g.strength for g in grades] == sorted((g.strength for g in grades), reverse=True)
    assert [g.reaction_delay for g in grades] == sorted(g.reaction_delay for g in grades)


def test_unknown_profile_names_the_valid_ones() -> None:
    with pytest.raises(PatientError) as err:
        load_profile('zombie')
    assert 'zombie' in str(err.value)
    for name in list_profiles():
        assert name in str(err.value)


@pytest.mark.parametrize(('text', 'field_name', 'words'), [
    ('strength: .nan\n', 'strength', ['NaN']),
    ('strength: -0.3\n', 'strength', ['negative strength']),
    ('reaction_delay: -0.1\n', 'reaction_delay', ['out of range']),
    ('impairment_min_weight: 0.05\n', 'impairment_min_weight', ['0.1']),
    ('impairment_centre: [0.5, .nan]\n', 'impairment_centre', ['NaN']),
    ('voluntary: 1\n', 'voluntary', ['true or false']),
    ('strenght: 0.5\n', 'strenght', ['unknown key']),
])
def test_bad_profile_file_names_the_field_and_the_file(tmp_path: Path, text: str,
                                                        field_name: str,
                                                        words: list[str]) -> None:
    path = tmp_path / 'bad_subject.yaml'
    path.write_text('base: healthy\n' + text, encoding='utf-8')
    with pytest.raises(PatientError) as err:
        load_profile(path)
    assert err.value.field_name == field_name
    assert field_name in str(err.value)
    assert str(path) in str(err.value)
    for word in words:
        assert word in str(err.value)


def test_bad_overrides_and_cycles(tmp_path: Path) -> None:
    with pytest.raises(PatientError, match="'fatigue_floor'"):
        load_profile('mild', {'fatigue_floor': 1.5})
    with pytest.raises(PatientError, match="unknown key 'speed'"):
        load_profile('mild', {'speed': 1.0})
    with pytest.raises(PatientError, match="'tone_stiffness' is NaN"):
        PatientProfile(tone_stiffness=float('nan'))
    (tmp_path / 'a.yaml').write_text('base: b.yaml\n', encoding='utf-8')
    (tmp_path / 'b.yaml').write_text('base: a.yaml\n', encoding='utf-8')
    with pytest.raises(PatientError, match='cycle'):
        load_profile(tmp_path / 'a.yaml')
    own = tmp_path / 'mine.yaml'
    own.write_text('base: mild\nstrength: 0.4\n', encoding='utf-8')
    prof = load_profile(own)
    assert prof.name == 'mine' and prof.strength == 0.4 and prof.noise_variance == 0.001


def test_bad_patient_inputs() -> None:
    prof = load_profile('healthy')
    with pytest.raises(PatientError, match='joint_kind'):
        VirtualPatient(prof, 1, DT, 0, ['hinge'], [1.0])
    with pytest.raises(PatientError, match='flexion_sign'):
        VirtualPatient(prof, 1, DT, 0, ['revolute'], [0.5])
    with pytest.raises(PatientError, match='task_map'):
        VirtualPatient(load_profile('mild', {'impairment_space': 'task'}), 1, DT, 0,
                       ['revolute'], [1.0])
    patient = VirtualPatient(prof, 1, DT, 0, ['revolute'], [1.0])
    z = np.zeros(1)
    with pytest.raises(PatientError, match='not finite'):
        patient.step(0.0, np.array([math.nan]), z, z, z, z, z)


def test_task_space_region_uses_the_task_map() -> None:
    """Seed 003 section 5.2.3: impairment as a function of hand position (2-link arm)."""
    l1, l2 = 0.33, 0.35

    def hand(q: np.ndarray) -> np.ndarray:
        return np.array([l1 * math.cos(q[0]) + l2 * math.cos(q[0] + q[1]),
                         l1 * math.sin(q[0]) + l2 * math.sin(q[0] + q[1])])

    q_in = np.array([0.4, 1.2])
    prof = load_profile('severe', {'impairment_space': 'task',
                                   'impairment_centre': tuple(hand(q_in)),
                                   'impairment_radius': 0.1})
    patient = VirtualPatient(prof, 2, DT, 0, ['revolute', 'revolute'], [1.0, 1.0],
                             task_map=hand)
    z = np.zeros(2)
    patient.step(0.0, q_in, z, q_in + 0.1, z, z, z)
    assert np.allclose(patient.impairment_weight, 0.1)
    patient.step(0.0, q_in + 0.5, z, q_in + 0.6, z, z, z)
    assert np.allclose(patient.impairment_weight, 1.0)


def test_full_matrix_feedback_gains() -> None:
    """Seed 003 Table 5.1 gains as a coupled matrix: tau_fb = -K_p e - K_d e'."""
    prof = load_profile('arm_healthy')
    patient = VirtualPatient(prof, 2, DT, 0, ['revolute', 'revolute'], [1.0, 1.0])
    kp, kd = patient.gains
    assert np.array_equal(kp, [[15.0, 6.0], [6.0, 15.0]])
    assert np.array_equal(kd, [[2.5, 1.0], [1.0, 2.5]])
    q, qd = np.array([0.3, 1.1]), np.array([0.2, -0.1])
    q_d, z = np.array([0.5, 1.0]), np.zeros(2)
    patient.step(0.0, q, qd, q_d, z, z, z)
    expected = kp @ (q_d - q) + kd @ (z - qd)   # no tone, no gravity, target at rest
    assert np.allclose(patient.voluntary_effort, expected, rtol=1e-12, atol=1e-12)
    with pytest.raises(PatientError, match='kp has 3 values'):
        VirtualPatient(load_profile('healthy', {'kp': [1.0, 2.0, 3.0]}), 2, DT, 0,
                       ['revolute', 'revolute'], [1.0, 1.0])


def test_restarted_noise_is_the_same_stream_whatever_the_idle_time_before_it() -> None:
    """Two runs of one subject that start the exercise after different idle times see the
    same motor noise from the start on (fair A/B comparisons, seed 003 ch. 5)."""
    from rehab_sim.core.sim import Simulator
    profile = load_profile('arm_impaired')
    arm = Simulator('planar_arm')
    zero = np.zeros(2)
    home = np.array([0.6, 1.6])   # rad, a posture in the planar arm's range

    def noise_after_start(idle_steps: int, late_steps: int, n: int) -> np.ndarray:
        pat = arm.make_patient(profile, 7)
        pat.reset()
        for k in range(idle_steps + late_steps):
            pat.step(pat.dt * k, home, zero, home, zero, zero, zero)
        # The start is learned of late_steps after it happened.
        pat.restart_noise(late_steps)
        out = []
        for k in range(n):
            pat.step(pat.dt * k, home, zero, home, zero, zero, zero)
            out.append(pat.involuntary_effort.copy())
        return np.array(out)

    a = noise_after_start(500, 0, 300)
    b = noise_after_start(1800, 0, 300)
    np.testing.assert_array_equal(a, b)
    # Learned of 5 steps late: the stream is where it would be 5 steps after the start.
    c = noise_after_start(1200, 5, 295)
    np.testing.assert_allclose(c, a[5:], rtol=0, atol=1e-15)
    assert float(np.std(a)) > 0.0   # the noise is on (variance 0.001 N*m^2)
    with pytest.raises(PatientError, match='elapsed_steps'):
        arm.make_patient(profile, 7).restart_noise(-1)


def test_simulator_holds_the_noise_until_the_exercise_starts() -> None:
    """patient_noise_from_start: the limb stays put before the start whatever the idle
    time, and the noise runs from the start on."""
    from rehab_sim.core.sim import SimConfig, Simulator
    sim = Simulator('planar_arm', SimConfig(patient_noise_from_start=True))
    pat = sim.make_patient(load_profile('arm_impaired'), 3)
    sim.set_patient(pat)
    q0 = sim.reset().position.copy()
    for _ in range(300):
        st = sim.step()
        assert not np.any(pat.involuntary_effort)
    np.testing.assert_array_equal(st.position, q0)
    sim.restart_patient_noise(st.time - 0.01)     # the start was 10 ms ago
    moved = []
    for _ in range(300):
        moved.append(float(np.abs(sim.step().position - q0).max()))
    assert np.any(pat.involuntary_effort) and moved[-1] > 0.0
    with pytest.raises(Exception, match='after the current sim time'):
        sim.restart_patient_noise(sim.state.time + 1.0)
    # A reset holds it again.
    sim.reset()
    sim.step()
    assert not np.any(pat.involuntary_effort)
