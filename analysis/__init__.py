"""Design and analysis scripts of relaxhover (paper section 3, docs/model.md §M14-§M25).

Modules
-------
gains
    Feedback-gain design on the ideally inverted chain of integrators with a first-order lag
    (LQR of docs/model.md §M25, pole placement), reference models and their delay filters.
loops
    Loop analysis of the discrete inner INDI loop at Ts = 2.5 ms (python-control).
spinup_basin
    Where a single-rotor spin-up can start: precession and polhode diagnostics, and the basin of a
    quasi-static spin-up law on the rates subsystem (``docs/ocp-from-hover.md``).
stability
    Floquet stability of the passive closed loop at the relaxed hover.
"""

__all__ = ["gains", "loops", "spinup_basin", "stability"]
