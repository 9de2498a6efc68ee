"""Re-running a recorded run offline and comparing its contact force (``panto resimulate``).

The parameters come from the recording (``panto_run`` metadata, else the recorded
``/pantograph/run_info``). The control u_k is the one the plant applied, the ``u`` of the
recorded ``/pantograph/state`` of step k: after the plant's command gate (a non-finite
command rejected and the last one held, a command beyond u_max saturated, a missing command
held or zeroed by the timeout policy), so every valid run re-simulates. The steps where the
command sent on ``/pantograph/command`` differs from the applied u are reported. (Without a
recorded state the sent commands are used, without either u = 0.) The support samples at the
RK4 stage times come from the recorded ``/catenary/support`` when every step has them (else
eq. (1)). The integrator is run offline and its contact force compared with the recorded
``/contact_force`` step by step; a recording with missing steps is reported as such
(:mod:`panto_sim.recording.integrity`) and never passes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from panto_sim.model.integrator import Integrator, SimulationError
from panto_sim.recording.integrity import gap_report
from panto_sim.recording.reader import RunFileError, open_run
from panto_sim.topics import COMMAND_TOPIC, STATE_TOPIC, SUPPORT_TOPIC


@dataclass
class Resimulation:
    """The outcome of :func:`resimulate`."""

    max_delta: float        # max |dF| over the compared steps [N]
    compared: int           # steps compared
    mode: str               # lockstep / realtime / unknown
    notes: list = field(default_factory=list)
    missing: list = field(default_factory=list)   # lines: steps missing in the recording


def _by_step(series: dict, column: str, steps: int):
    """(values (steps,), present (steps,) bool) of one recorded column by step."""
    values = np.full(steps, np.nan)
    present = np.zeros(steps, dtype=bool)
    inside = (series['step'] >= 0) & (series['step'] < steps)
    values[series['step'][inside]] = series[column][inside]
    present[series['step'][inside]] = True
    return values, present


def _steps_text(mask) -> str:
    where = np.flatnonzero(mask)
    return f'{len(where)} step(s) (first {where[0]}, last {where[-1]})'


def compare_sent_applied(sent, has_sent, applied, has_applied) -> list:
    """Notes on the steps where the sent command differs from the applied u."""
    both = has_sent & has_applied
    differ = both & ~(sent == applied)
    notes = []
    if differ.any():
        rejected = differ & ~np.isfinite(sent)
        limited = differ & np.isfinite(sent) & (np.abs(sent) > np.abs(applied))
        other = differ & ~rejected & ~limited
        kinds = [(rejected, 'non-finite (rejected, the policy applied)'),
                 (limited, 'beyond the limit (saturated or rejected)'), (other, 'other')]
        notes.append(f'sent and applied command differ at {_steps_text(differ)}: ' + ', '.join(
            f'{int(mask.sum())} {text}' for mask, text in kinds if mask.any()))
    unanswered = has_applied & ~has_sent
    if has_sent.any() and unanswered.any():
        notes.append(f'no command sent for {_steps_text(unanswered)}: the applied u (held '
                     f'or zero by the timeout policy) was used')
    return notes


def recorded_inputs(run_file, params):
    """(u (N,), s_stage (N, 3) or None, sd_stage or None, notes) from a recording."""
    steps = params.steps
    notes = []
    sent = has_sent = applied = has_applied = None
    if run_file.has(COMMAND_TOPIC):
        sent, has_sent = _by_step(run_file.series(COMMAND_TOPIC), 'force', steps)
    if run_file.has(STATE_TOPIC):
        applied, has_applied = _by_step(run_file.series(STATE_TOPIC, ('u',)), 'u', steps)
    if applied is not None:
        u = np.where(has_applied, applied, 0.0)
        notes.append(f'commands: the applied u of the recorded {STATE_TOPIC}')
        if sent is not None:
            notes.append(f'sent: recorded {COMMAND_TOPIC} ({int(has_sent.sum())} steps)')
            notes += compare_sent_applied(sent, has_sent, applied, has_applied)
            fill = ~has_applied & has_sent & np.isfinite(sent)
            u[fill] = sent[fill]
            if fill.any():
                notes.append(f'{_steps_text(fill)} without recorded state: u taken from '
                             f'the sent command')
            has_applied = has_applied | fill
        if not has_applied.all():
            notes.append(f'{_steps_text(~has_applied)} without recorded state or command: '
                         f'u = 0 there')
    elif sent is not None:
        u = np.where(has_sent & np.isfinite(sent), sent, 0.0)
        notes.append(f'commands: recorded {COMMAND_TOPIC} as sent (no {STATE_TOPIC} '
                     f'recorded); u = 0 where none')
    else:
        u = np.zeros(steps)
        notes.append('commands: none recorded: u = 0')
    s_stage, sd_stage = recorded_support(run_file, steps)
    notes.append('support: recorded /catenary/support stage samples' if s_stage is not None
                 else 'support: eq. (1) from the recorded parameters')
    return u, s_stage, sd_stage, notes


def recorded_support(run_file, steps: int):
    """Support stage samples (s_stage, sd_stage), each (N, 3), if every step has them."""
    if not run_file.has(SUPPORT_TOPIC):
        return None, None
    sup = run_file.series(SUPPORT_TOPIC)
    inside = (sup['step'] >= 0) & (sup['step'] < steps) & (sup['step_dt'] > 0)
    covered = np.zeros(steps, dtype=bool)
    covered[sup['step'][inside]] = True
    if not covered.all():
        return None, None
    k = sup['step'][inside]
    s_stage, sd_stage = np.zeros((steps, 3)), np.zeros((steps, 3))
    s_stage[k] = np.column_stack([sup['s'], sup['s_half'], sup['s_end']])[inside]
    sd_stage[k] = np.column_stack([sup['s_dot'], sup['s_dot_half'], sup['s_dot_end']])[inside]
    return s_stage, sd_stage


def resimulate(path: str) -> Resimulation:
    """Re-simulate a recording and compare its contact force (RunFileError if unusable)."""
    run_file = open_run(path)
    params = run_file.parameters()
    meta = run_file.run_metadata()
    u, s_stage, sd_stage, notes = recorded_inputs(run_file, params)
    try:
        traj = Integrator(params).run(u=u, steps=params.steps, s_stage=s_stage,
                                      sd_stage=sd_stage)
    except SimulationError as exc:
        raise RunFileError(f'{path}: the re-simulation failed: {exc}') from None
    force = run_file.contact_force()
    inside = (force['step'] >= 0) & (force['step'] <= params.steps)
    if not np.any(inside):
        raise RunFileError(f'{path}: no recorded contact force on the run\'s step grid')
    k = force['step'][inside]
    delta = np.abs(traj.contact_force[k] - force['force'][inside])
    worst = int(k[int(np.argmax(delta))])
    notes.append(f'worst step {worst} (t = {worst * params.dt:g} s)')
    if len(k) != params.steps + 1:
        notes.append(f'{params.steps + 1 - len(k)} step(s) of the run have no recorded force')
    return Resimulation(float(delta.max()), len(k), meta.get('mode', 'unknown'), notes,
                        gap_report(run_file))
