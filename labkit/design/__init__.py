"""Controller designs from the seed documents.

Every design hands over controllers that own their sample period (``Ts``, ``transfer()``);
:func:`pid_controller` is the kit's one PID factory. Their checks and simulations run in the
one sampled loop, :mod:`labkit.loop`.

- pid: Tustin PID forms of seed 001 (3.19, 3.21, 3.22, 3.23), PI by matching, anti-windup,
  the PID factory ``pid_controller(Kp=, Ti=, Td=, N=, Ts=, umin=, umax=, aw=, Tt=)``
- leadlag: lead-lag by cancellation (seed 000)
- statefeedback: state feedback + integral action + observer (seed 001 ch. 5)
- rst: RST by the Bezout equation (seed 002)
"""

from __future__ import annotations

from labkit.i18n import _


def __getattr__(name):  # lazy: keep ``import labkit.design`` light
    table = {
        "pi_tustin": "pid", "pid_tustin": "pid", "pi_matching": "pid",
        "pd_tustin": "pid", "pid_three_part": "pid", "pid_vector": "pid",
        "pid_continuous": "pid", "pi_cancellation": "pid", "zoh_first_order": "pid",
        "simulate_pid": "pid", "pid_controller": "pid", "pi_explore": "pid",
        "PIDLaw": "pid", "RecursiveLaw": "leadlag", "RSTLaw": "rst", "SSLaw": "statefeedback",
        "leadlag_cancel": "leadlag", "simulate_recursive": "leadlag",
        "scale_frequency": "leadlag", "LeadLagDesign": "leadlag",
        "rst_place": "rst",
        "robust_tracking": "statefeedback", "state_feedback": "statefeedback",
        "observer_gain": "statefeedback", "simulate_ss": "statefeedback",
        "pid_to_rst": "rst", "rst_to_pid": "rst", "simulate_rst": "rst",
    }
    if name in table:
        import importlib

        return getattr(importlib.import_module(f"labkit.design.{table[name]}"), name)
    raise AttributeError(_("module 'labkit.design' has no attribute {name!r}").format(name=name))
