"""What the plant loop reports: the diagnostics values and the end-of-run input report."""

from __future__ import annotations


def status_values(plant, k: int) -> dict:
    """The counters and timing of a run (totals) at step k, for /diagnostics."""
    rate, rtf = plant.stats.rates()
    st, gate = plant.stats, plant.gate
    values = {
        'mode': plant.settings.mode, 'step': k, 'sim_time_s': f'{k * plant.dt:.6f}',
        'steps_total': plant.steps, 'step_rate_hz': f'{rate:.1f}',
        'real_time_factor': f'{rtf:.3f}',
        'max_constraint_pos_m': f'{st.max_constraint_pos:.3e}',
        'max_constraint_vel_mps': f'{st.max_constraint_vel:.3e}',
        'commands_received': plant.commands.received, 'commands_used': st.commands_used,
        'commands_missed': st.commands_missed, 'commands_stale': plant.commands.stale,
        'commands_rejected_nonfinite': gate.rejected_nonfinite,
        'commands_rejected_limit': gate.rejected_limit, 'commands_saturated': gate.saturated,
        'support_received': plant.support.received, 'support_missed': st.support_missed,
        'support_taylor': st.support_taylor, 'clock_retriggers': st.retriggers,
        'uplift_received': plant.uplift.received, 'uplift_missed': plant.uplift_missed,
        'timeout_policy': plant.settings.timeout_policy,
        'incompatible_types': len(plant.interface_problems),
    }
    for i, line in enumerate(plant.interface_problems):
        values[f'incompatible_type_{i}'] = line
    if plant.settings.mode == 'realtime' and plant.coupled is not None:
        values.update({'predictions_pipelined': st.predictions_pipelined,
                       'predictions_waited': st.predictions_waited,
                       'predictions_inexact': st.predictions_inexact,
                       'predictions_extrapolated': st.predictions_extrapolated,
                       'max_extrapolation_steps': st.max_extrapolation,
                       'max_extrapolation_error_m': f'{st.max_extrapolation_error:.3e}'})
    if plant.settings.mode == 'realtime':
        values.update({'deadline_misses': st.deadline_misses,
                       'max_lateness_ms': f'{st.max_lateness * 1e3:.3f}',
                       'last_lateness_ms': f'{st.last_lateness * 1e3:.3f}'})
    return values



def input_report(plant) -> str:
    """One line: what became of the inputs of a run (printed at the end of every run)."""
    st, gate = plant.stats, plant.gate
    return (f'input report: commands used {st.commands_used} missed {st.commands_missed} '
            f'rejected {gate.rejected_nonfinite + gate.rejected_limit} saturated '
            f'{gate.saturated} stale {plant.commands.stale}; support missed '
            f'{st.support_missed} taylor {st.support_taylor}'
            + (f'; uplift missed {plant.uplift_missed}' if plant.uplift_missed else '')
            + (f'; catenary predictions pipelined {st.predictions_pipelined} waited '
               f'{st.predictions_waited} inexact {st.predictions_inexact} extrapolated '
               f'{st.predictions_extrapolated} (up to {st.max_extrapolation} steps, |s - the '
               f'line\'s s| <= {st.max_extrapolation_error * 1e3:.3f} mm)'
               if plant.settings.mode == 'realtime' and plant.coupled is not None else '')
            + ''.join(f'; {line}' for line in plant.interface_problems))
