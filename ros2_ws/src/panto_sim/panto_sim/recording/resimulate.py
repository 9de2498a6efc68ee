"""Re-running a recorded run offline and comparing its contact force (``panto resimulate``).

The parameters come from the recording (``panto_run`` metadata, else the recorded
``/pantograph/run_info``), the control u_k from the recorded ``/pantograph/command`` stream
by step (u = 0 without command topic; a step without command takes the u the simulator
reported in ``/pantograph/state``, else 0), and the support samples at the RK4 stage times
from the recorded ``/catenary/support`` when every step has them (else eq. (1)).  The
integrator is run offline and its contact force compared with the recorded
``/contact_force`` step by step.
"""

from __future__ import annotations

import numpy as np

from panto_sim.model.integrator import Integrator, SimulationError
from panto_sim.recording.reader import RunFileError, open_run

def recorded_inputs(run_file, params):
    """(u (N,), s_stage (N, 3) or None, sd_stage or None, notes) from a recording."""
    steps = params.steps
    notes = []
    u = np.zeros(steps)
    have = np.zeros(steps, dtype=bool)
    if run_file.has('/pantograph/command'):
        cmd = run_file.series('/pantograph/command')
        inside = (cmd['step'] >= 0) & (cmd['step'] < steps)
        u[cmd['step'][inside]] = cmd['force'][inside]
        have[cmd['step'][inside]] = True
        missing = int(steps - have.sum())
        if missing:
            if run_file.has('/pantograph/state'):
                state = run_file.series('/pantograph/state', ('u',))
                fill = (state['step'] >= 0) & (state['step'] < steps)
                sel = fill & ~have[np.clip(state['step'], 0, steps - 1)]
                u[state['step'][sel]] = state['u'][sel]
                notes.append(f'{missing} step(s) without command: u taken from the recorded '
                             f'state')
            else:
                notes.append(f'{missing} step(s) without command: u = 0 there')
        source = 'recorded /pantograph/command'
    else:
        source = 'none recorded: u = 0'
    notes.insert(0, f'commands: {source}')
    s_stage = sd_stage = None
    if run_file.has('/catenary/support'):
        sup = run_file.series('/catenary/support')
        inside = (sup['step'] >= 0) & (sup['step'] < steps) & (sup['step_dt'] > 0)
        covered = np.zeros(steps, dtype=bool)
        covered[sup['step'][inside]] = True
        if covered.all():
            s_stage = np.zeros((steps, 3))
            sd_stage = np.zeros((steps, 3))
            k = sup['step'][inside]
            s_stage[k] = np.column_stack([sup['s'], sup['s_half'], sup['s_end']])[inside]
            sd_stage[k] = np.column_stack([sup['s_dot'], sup['s_dot_half'],
                                           sup['s_dot_end']])[inside]
            notes.append('support: recorded /catenary/support stage samples')
    if s_stage is None:
        notes.append('support: eq. (1) from the recorded parameters')
    return u, s_stage, sd_stage, notes


def resimulate(path: str):
    """(max |dF| [N], steps compared, mode, notes) for a recording."""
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
    return float(delta.max()), len(k), meta.get('mode', 'unknown'), notes
