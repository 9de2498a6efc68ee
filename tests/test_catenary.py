"""The finite-element overhead line against independent truths: the string and the tensioned
beam (closed forms), wave speed and eigenfrequencies of a string, Newmark's discrete energy
balance, and a directly refactorized solve for the slack droppers."""

import math
import subprocess

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse.linalg

from panto_sim.catenary.banded import (
    BandedCholesky,
    band_to_sparse,
    lower_band,
    symv,
)
from panto_sim.catenary.description import (
    CatenaryDescription,
    CatenaryError,
    load_catenary,
    preset_path,
)
from panto_sim.catenary.line import ElasticLine
from panto_sim.catenary.structure import Structure
from panto_sim.catenary.tools import moving_load, static_deflection, static_stiffness


@pytest.fixture(scope='module')
def reference():
    return load_catenary()


def single_wire(reference, length=20.0, **changes):
    """One span without droppers: the contact wire alone between two pinned supports."""
    return reference.replace(spans=1, span_length=length, droppers_per_span=0,
                             steady_arm_mass=0.0, **changes)


# ---------------------------------------------------------------------------- description
def test_reference_preset_holds_the_specified_line(reference):
    expected = dict(spans=10, span_length=55.0, system_height=1.2, speed=83.333,
                    contact_tension=20000.0, contact_mass_per_length=1.35,
                    contact_bending_stiffness=195.0, messenger_tension=16000.0,
                    messenger_mass_per_length=1.07, messenger_bending_stiffness=100.0,
                    droppers_per_span=9, dropper_first=4.5, dropper_spacing=5.75,
                    dropper_stiffness=1.0e5, dropper_mass=0.195,
                    dropper_contact_clamp_mass=0.165, dropper_messenger_clamp_mass=0.117,
                    steady_arm_mass=1.0, steady_arm_stiffness=0.0, rayleigh_alpha=0.0125,
                    rayleigh_beta=1.0e-4, pre_sag=0.0, element_length=0.25)
    assert {k: getattr(reference, k) for k in expected} == expected
    assert reference.x0 == 55.0 and reference.length == 550.0
    # f1 and f2 of eq. (1) are the span and dropper passing frequencies
    assert reference.speed / reference.span_length == pytest.approx(1.515, abs=5e-4)
    assert reference.speed / reference.dropper_spacing == pytest.approx(14.49, abs=5e-3)


def test_description_errors_name_the_key(tmp_path):
    text = open(preset_path(), encoding='utf-8').read()
    cases = {
        'unknown': (text + 'colour: red\n', 'unknown key(s) colour'),
        'missing': (text.replace('system_height: 1.2', ''), 'missing key(s) system_height'),
        'negative': (text.replace('tension: 20000.0', 'tension: -1.0'),
                     'contact_wire.tension = -1 N: must be > 0'),
        'text': (text.replace('mass: 1.0 ', 'mass: heavy '), 'steady_arm.mass: expected a'),
        'fraction': (text.replace('per_span: 9', 'per_span: 2.5'),
                     'droppers.per_span = 2.5: must be a whole number'),
        'duplicate': (text + 'speed: 1.0\n', 'duplicate key'),
    }
    for name, (body, message) in cases.items():
        path = tmp_path / f'{name}.yaml'
        path.write_text(body, encoding='utf-8')
        with pytest.raises(CatenaryError, match=message.replace('(', r'\(').replace(')', r'\)')):
            load_catenary(str(path))
    with pytest.raises(CatenaryError, match='last dropper'):
        CatenaryDescription(dropper_spacing=6.5)


# ---------------------------------------------------------------------------- statics
def test_string_under_a_point_force_is_exact(reference):
    """EI = 0: w(a) = F a (L - a) / (T L) at every load point (1e-6 relative)."""
    line = single_wire(reference, contact_bending_stiffness=0.0)
    structure = Structure(line)
    length, tension = line.span_length, line.contact_tension
    for a in (0.25, 3.25, 8.0, 10.0, 17.5):
        w = static_deflection(structure, a, 250.0)
        assert w == pytest.approx(250.0 * a * (length - a) / (tension * length), rel=1e-6)


def test_tensioned_beam_converges_at_the_hermite_rate(reference):
    """EI > 0, pinned ends: w(a) = F/T [a (L-a)/L - sinh(la) sinh(l(L-a)) / (l sinh(lL))],
    l^2 = T/EI; the nodal error of Hermite elements falls as h^4."""
    bending, length, a = 20000.0, 20.0, 8.0
    line = single_wire(reference, length, contact_bending_stiffness=bending)
    lam = math.sqrt(line.contact_tension / bending)
    exact = (a * (length - a) / length - math.sinh(lam * a) * math.sinh(lam * (length - a))
             / (lam * math.sinh(lam * length))) / line.contact_tension
    errors = [abs(static_deflection(Structure(line.replace(element_length=h)), a) / exact - 1)
              for h in (2.0, 1.0, 0.5, 0.25)]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-6
    assert np.all(rates > 3.5), rates


def test_static_design_state_is_an_equilibrium_at_the_design_heights(reference):
    description = reference.replace(spans=3, pre_sag=0.04)
    line = ElasticLine(description, 1e-3)
    st, static = line.structure, line.static
    # the contact wire passes through its design height at every dropper
    xi = (np.array(description.dropper_x) % 55.0) / 55.0
    assert np.allclose(static.u[st.dropper_contact], -0.16 * xi * (1 - xi), atol=1e-12)
    # wires' stiffness times deflection = gravity + dropper tensions (up on the contact
    # wire, down on the messenger)
    force = st.gravity_load.copy()
    np.add.at(force, st.dropper_contact, static.dropper_tension)
    np.add.at(force, st.dropper_messenger, -static.dropper_tension)
    residual = symv(st.stiffness_wires, static.u) - force
    assert np.abs(residual).max() < 1e-9 * np.abs(force).max()
    assert np.all(static.dropper_tension > 0)


def test_a_dropper_cut_short_is_an_equilibrium_with_its_shorter_length(reference):
    """Dropper 4 of span 1 cut 20 mm short: the wires (without droppers) balance gravity and
    the new tensions, and every dropper's tension change is k times its change of stretch,
    the cut one's stretch counted from its 20 mm shorter unstretched length."""
    description = reference.replace(spans=3)
    nominal = ElasticLine(description, 1e-3).static
    cut = description.replace(dropper_defect_span=1, dropper_defect_dropper=4,
                              dropper_defect_shortening=0.02)
    line = ElasticLine(cut, 1e-3)
    st, static = line.structure, line.static
    force = st.gravity_load.copy()
    np.add.at(force, st.dropper_contact, static.dropper_tension)
    np.add.at(force, st.dropper_messenger, -static.dropper_tension)
    residual = symv(st.stiffness_wires, static.u) - force
    assert np.abs(residual).max() < 1e-9 * np.abs(force).max()
    j = cut.dropper_defect
    assert j == 13 and cut.dropper_x[j] == 55.0 + 4.5 + 4 * 5.75
    stretch = np.zeros(len(cut.dropper_x))
    stretch[j] = 0.02
    change = static.dropper_length - nominal.dropper_length + stretch
    assert np.allclose(static.dropper_tension - nominal.dropper_tension,
                       cut.dropper_stiffness * change, rtol=0, atol=1e-6)
    lift = static.u[st.dropper_contact] - nominal.u[st.dropper_contact]
    assert 0.005 < lift[j] < 0.02                      # the wire rises there, less than 20 mm
    assert np.abs(np.delete(lift, [j - 1, j, j + 1])).max() < 0.02 * lift[j]
    with pytest.raises(CatenaryError, match='dropper_defect: span 3, dropper 0 is not on'):
        description.replace(dropper_defect_span=3, dropper_defect_shortening=0.02)
    with pytest.raises(CatenaryError, match='slackens dropper'):
        ElasticLine(cut.replace(dropper_defect_shortening=0.5), 1e-3)


def test_reference_static_stiffness_matches_the_independent_model(reference):
    x, stiffness = static_stiffness(reference, 4)
    assert x[0] == 220.0 and x[-1] == 275.0 and len(x) == 221
    middle = (x > 240.0) & (x < 255.0)
    assert stiffness[middle].min() == pytest.approx(2250.0, rel=0.01)   # between droppers
    assert stiffness.min() == stiffness[middle].min()
    assert 4000.0 < stiffness[0] < 5000.0 and stiffness.max() < 6000.0   # support, droppers


# ---------------------------------------------------------------------------- dynamics
def test_string_eigenfrequencies(reference):
    """f_n = n / (2L) sqrt(T / rho A) (string), sqrt(1 + EI (n pi/L)^2 / T) times that
    for a pinned tensioned beam."""
    for bending, tolerance in ((0.0, 2e-3), (195.0, 1e-6)):
        description = single_wire(reference, contact_bending_stiffness=bending)
        st = Structure(description)
        dofs = st.contact.dof[st.contact.dof >= 0]
        mass = band_to_sparse(st.mass)[dofs][:, dofs].toarray()
        stiffness = band_to_sparse(st.stiffness)[dofs][:, dofs].toarray()
        omega = np.sqrt(scipy.linalg.eigh(stiffness, mass, eigvals_only=True)[:5])
        n = np.arange(1, 6)
        length, tension = description.span_length, description.contact_tension
        exact = n / (2 * length) * math.sqrt(tension / description.contact_mass_per_length) \
            * np.sqrt(1 + bending * (n * math.pi / length) ** 2 / tension)
        assert np.allclose(omega / (2 * math.pi), exact, rtol=tolerance)


def test_pulse_travels_at_the_wave_speed(reference):
    """A force pulse on a long string: the velocity peak moves at sqrt(T / rho A) (1 %)."""
    description = single_wire(reference, 120.0, contact_bending_stiffness=0.0,
                              rayleigh_alpha=0.0, rayleigh_beta=0.0, element_length=0.125)
    dt = 2.5e-4
    line = ElasticLine(description, dt, x0=30.0, speed=0.0)
    probes = (50.0, 90.0)
    history = []
    for k in range(2400):
        t = (k + 1) * dt
        line.advance(100.0 * math.exp(-((t - 0.05) / 0.015) ** 2))
        history.append([line.velocity(x) for x in probes])
    history = np.array(history)

    def peak_time(column):
        i = int(np.argmax(column))
        a, b, c = column[i - 1:i + 2]
        return (i + 1 + 0.5 * (a - c) / (a - 2 * b + c)) * dt

    speed = (probes[1] - probes[0]) / (peak_time(history[:, 1]) - peak_time(history[:, 0]))
    exact = math.sqrt(description.contact_tension / description.contact_mass_per_length)
    assert speed == pytest.approx(exact, rel=0.01)


def undamped(reference, spans=2):
    return reference.replace(spans=spans, rayleigh_alpha=0.0, rayleigh_beta=0.0)


def test_undamped_energy_is_conserved_and_balances_the_work(reference):
    """Average acceleration: E_{k+1} - E_k = (u_{k+1} - u_k) . (f_k + f_{k+1}) / 2 exactly,
    and E constant over 10^4 free steps (no dropper slackens at this force)."""
    line = ElasticLine(undamped(reference), 1e-3)
    work, previous = 0.0, np.zeros(line.n_dof)
    for k in range(100):
        force = 60.0 * math.sin(math.pi * (k + 1) / 100) ** 2
        before = line.u.copy()
        line.advance(force)
        load = force * line.contact_load(line.contact_x(k + 1))
        work += 0.5 * (line.u - before) @ (load + previous)
        previous = load
    assert not line.slack.any()
    energy = line.energy()
    assert energy > 0.1 and energy == pytest.approx(work, rel=1e-9)
    free = ElasticLine(undamped(reference), 1e-3, speed=0.0)   # fixed point: no more work
    free.restore(line.save())
    energies = []
    for _ in range(10_000):
        free.advance(0.0)
        energies.append(free.energy())
    assert np.ptp(energies) < 1e-9 * energy


def test_prediction_is_the_affine_map_of_the_step(reference):
    """s_{k+1} = s_free + c_s F and s_dot_{k+1} = s_dot_free + c_s_dot F, exactly on steps
    that keep the dropper set; c_s and c_s_dot also equal finite differences in F."""
    line = ElasticLine(reference.replace(spans=3), 1e-3)
    twin = ElasticLine(reference.replace(spans=3), 1e-3)
    checked = 0
    for k in range(60):
        force = 90.0 + 20.0 * math.sin(k / 7.0)
        p = line.predict()
        assert p.x_next == pytest.approx(line.contact_x(k + 1))
        slack = line.slack.copy()
        line.advance(force)
        twin.advance(force + 1.0)
        after, other = line.predict(), twin.predict()
        if np.array_equal(slack, line.slack) and np.array_equal(slack, twin.slack):
            checked += 1
            assert after.s == pytest.approx(p.s_free + p.c_s * force, abs=1e-14)
            assert after.s_dot == pytest.approx(p.s_dot_free + p.c_s_dot * force, abs=1e-11)
            assert other.s - after.s == pytest.approx(p.c_s, rel=1e-6)          # d s / d F
            assert other.s_dot - after.s_dot == pytest.approx(p.c_s_dot, rel=1e-6)
        twin.restore(line.save())
    assert checked >= 40
    # s is the height at x_c: static profile plus dynamic displacement, Hermite-interpolated
    x = line.contact_x(line.k)
    assert after.s == pytest.approx(line.height(x), abs=1e-15)
    assert line.uplift(x) > 5e-3 and p.c_s > 0


def test_droppers_slacken_under_a_large_uplift_and_never_push(reference):
    description = reference.replace(spans=3)
    line = ElasticLine(description, 1e-3, x0=82.5, speed=0.0)
    static_length = line.static.dropper_length
    seen_slack = 0
    for k in range(300):
        line.advance(12.0 * min(k + 1, 200))            # ramp to 2.4 kN at midspan
        tension = line.dropper_tensions()
        assert np.all(tension >= 0.0)
        # the droppers' state read back from the wire shapes (an independent reader)
        x, contact, messenger = line.shape()
        nodes = line.structure.dropper_nodes
        elongation = (messenger[nodes] - contact[nodes]) - static_length
        elastic = line.T0 + description.dropper_stiffness * elongation
        assert np.array_equal(line.slack, elastic < 0.0)
        assert np.allclose(tension, np.maximum(elastic, 0.0), atol=1e-6)
        seen_slack = max(seen_slack, int(line.slack.sum()))
    assert seen_slack >= 5


def test_slack_step_equals_a_refactorized_solve(reference):
    """Woodbury on the precomputed responses == the step's matrix rebuilt without the slack
    droppers (their spring, damping and static tension removed) and solved directly."""
    line = ElasticLine(reference.replace(spans=3), 1e-3, x0=82.5, speed=0.0)
    for k in range(150):
        line.advance(15.0 * (k + 1))
    slack = line.slack.copy()
    assert slack.sum() >= 3
    st, dt, alpha, beta = line.structure, line.dt, line.alpha, line.beta
    stiffness = st.stiffness.copy()
    st.add_springs(stiffness, st.dropper_contact[slack], st.dropper_messenger[slack],
                   -st.dropper_stiffness[slack])
    matrix = band_to_sparse((1 + 2 * beta / dt) * stiffness
                            + (4 / dt ** 2 + 2 * alpha / dt) * st.mass)
    rate = 2 / dt * line.u + line.v
    rhs = symv(st.mass, 4 / dt ** 2 * line.u + 4 / dt * line.v + line.a + alpha * rate) \
        + symv(stiffness, beta * rate)
    np.add.at(rhs, st.dropper_messenger[slack], line.T0[slack])     # tension no longer
    np.add.at(rhs, st.dropper_contact[slack], -line.T0[slack])      # holds the wires
    force = 15.0 * 151
    direct = scipy.sparse.linalg.spsolve(matrix, rhs + force * line.contact_load(82.5))
    line.advance(force)
    assert np.array_equal(line.slack, slack)
    assert np.abs(line.u - direct).max() < 1e-10 * np.abs(direct).max()


def test_banded_cholesky_matches_lapack(reference):
    line = ElasticLine(reference.replace(spans=2), 1e-3)
    rhs = np.random.default_rng(0).standard_normal(line.n_dof)
    expected = scipy.linalg.solveh_banded(line.A, rhs, lower=True)
    assert np.abs(BandedCholesky(line.A).solve(rhs) - expected).max() \
        < 1e-12 * np.abs(expected).max()
    assert np.allclose(symv(line.M, rhs), band_to_sparse(line.M) @ rhs, rtol=0, atol=1e-12)


def test_lower_band_form_round_trips_and_refuses_entries_beyond_the_band():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((12, 12))
    A = np.triu(np.tril(A + A.T, 4), -4)
    assert np.array_equal(band_to_sparse(lower_band(A, 4)).toarray(), A)
    with pytest.raises(ValueError, match='beyond the bandwidth'):
        lower_band(np.ones((3, 3)), 1)


def test_moving_load_starts_at_rest_and_lifts_the_wire(reference):
    description = reference.replace(spans=2)
    t, x, uplift = moving_load(description, 100.0, 69.444, 1e-3)
    assert t[0] == 0.0 and x[0] == 0.0 and uplift[0] == 0.0
    assert x[-1] <= description.length and x[-1] > description.length - 69.444e-3
    assert np.all(np.diff(t) > 0)
    middle = (x > 20.0) & (x < 90.0)
    assert 0.005 < uplift[middle].mean() < 0.1


def test_compiled_step_equals_the_numpy_reference(reference):
    """The numba kernels (one M mat-vec with the force-response recurrence, local solves)
    against the readable numpy step (M and K mat-vecs, full solves), droppers switching."""
    description = reference.replace(spans=3)
    fast, slow = ElasticLine(description, 1e-3), ElasticLine(description, 1e-3, compiled=False)
    switches = 0
    for k in range(700):
        force = 180.0 + 120.0 * math.sin(k / 9.0)
        a, b = fast.predict(), slow.predict()
        # rounding of u (~1e-15 m) times 2/dt in the rates
        for name, tolerance in (('s_free', 1e-12), ('s_dot_free', 1e-9), ('c_s', 1e-15),
                                ('c_s_dot', 1e-12), ('s', 1e-12), ('s_dot', 1e-9)):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9,
                                                     abs=tolerance)
        before = fast.slack.copy()
        fast.advance(force)
        slow.advance(force)
        assert np.array_equal(fast.slack, slow.slack)
        switches += int(np.sum(before != fast.slack))
    assert switches >= 4
    assert np.abs(fast.u - slow.u).max() < 1e-9 * np.abs(slow.u).max()
    assert fast.energy() == pytest.approx(slow.energy(), rel=1e-9)
    assert np.allclose(fast.dropper_tensions(), slow.dropper_tensions(), rtol=0, atol=1e-6)


# ---------------------------------------------------------------------------- the tools
def test_catenary_tools_write_the_columns_and_the_plots(tmp_path, capsys):
    from panto_sim.cli.main import main

    def panto(*args):
        try:
            code = main([str(a) for a in args])
        except SystemExit as exc:          # argparse errors
            code = exc.code
        captured = capsys.readouterr()
        return subprocess.CompletedProcess(args, code, captured.out, captured.err)

    text = open(preset_path(), encoding='utf-8').read().replace('count: 10', 'count: 2')
    line_file = tmp_path / 'two_spans.yaml'
    line_file.write_text(text, encoding='utf-8')
    result = panto('catenary', 'stiffness', '--catenary', line_file, '--span', 1,
                   '--out', tmp_path / 'k.csv')
    assert result.returncode == 0, result.stderr
    table = np.loadtxt(tmp_path / 'k.csv', delimiter=',', skiprows=1)
    assert open(tmp_path / 'k.csv').readline().strip() == 'x_m,stiffness_N_per_m'
    assert table[0, 0] == 55.0 and table[-1, 0] == 110.0
    assert np.isinf(table[-1, 1]) and np.all(np.isfinite(table[:-1, 1]))   # pinned end
    assert (tmp_path / 'k.png').stat().st_size > 1000
    result = panto('catenary', 'moving-load', '--catenary', line_file, '--force', 100,
                   '--speed', 83.333, '--dt', 2e-3, '--out', tmp_path / 'm.csv')
    assert result.returncode == 0, result.stderr
    assert open(tmp_path / 'm.csv').readline().strip() == 't_s,x_m,uplift_m'
    table = np.loadtxt(tmp_path / 'm.csv', delimiter=',', skiprows=1)
    assert table[0].tolist() == [0.0, 0.0, 0.0] and 109.8 < table[-1, 1] <= 110.0
    assert np.allclose(np.diff(table[:, 0]), 2e-3)
    assert (tmp_path / 'm.png').stat().st_size > 1000
    for args, message in (
            (('stiffness', '--span', 2, '--catenary', line_file), '--span 2: the line has '
                                                                  'spans 0-1'),
            (('moving-load', '--force', 'inf', '--speed', 80), 'argument --force'),
            (('moving-load', '--force', 1, '--speed', 0), 'argument --speed'),
            (('stiffness', '--catenary', tmp_path / 'none.yaml'), 'does not exist')):
        result = panto('catenary', *args, '--out', tmp_path / 'x.csv')
        assert result.returncode == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f'panto catenary {args[0]}: error: ')
        assert message in lines[0], lines[0]


def test_compiled_step_of_any_bandwidth_equals_the_reference(reference):
    """A string contact wire (EI = 0: linear elements, half-bandwidth 4) takes the generic
    compiled path."""
    description = reference.replace(spans=2, contact_bending_stiffness=0.0)
    fast, slow = ElasticLine(description, 1e-3), ElasticLine(description, 1e-3, compiled=False)
    assert fast.structure.bandwidth != 5
    for _ in range(300):
        assert fast.predict().s_free == pytest.approx(slow.predict().s_free, abs=1e-12)
        fast.advance(150.0)
        slow.advance(150.0)
    assert np.abs(fast.u - slow.u).max() < 1e-9 * np.abs(slow.u).max()
