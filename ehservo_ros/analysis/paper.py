"""
The seed paper's own numbers, in one place, for printing beside the project's results.

Everything here is quoted from Wang, Bai, Feng, *Electronics* 2023, 12, 1447 as summarised in
``shared/reference-plant.md`` sec. 5; nothing is computed from it. (The actuator envelope
printed beside the bandwidths is the project's, computed by ``core/envelope.py`` for the
bag's plant.)
"""

__all__ = [
    'PAPER',
    'PAPER_TABLE2',
    'PAPER_TABLE4',
    'PAPER_TABLE5',
    'PAPER_DOUBLE_TEN_HZ',
    'PAPER_RAMP_CREEP',
    'paper_family',
]

PAPER = 'Wang, Bai, Feng, Electronics 2023, 12, 1447'

# Table 4 (1 deg sines): frequency [Hz] -> family -> (magnitude error %, phase error deg).
# The paper prints the phase errors as magnitudes (no sign).
PAPER_TABLE4 = {
    13.0: {'PID': (7.1, 5.381), 'SMC': (3.5, 1.872)},
    14.0: {'PID': (11.8, 5.542), 'SMC': (5.9, 3.526)},
    15.0: {'PID': (16.1, 5.758), 'SMC': (8.6, 4.858)},
    16.0: {'PID': (20.0, 5.937), 'SMC': (11.3, 6.333)},
}

# Table 5 (ramp 0.001 deg/s), unit not stated by the paper. Its MSE is not the square of its
# RMSE (reference-plant.md sec. 7); the numbers are quoted as printed.
PAPER_TABLE5 = {
    'PID': {'mse': 6.8143e-7, 'mae': 2.1814e-5, 'rmse': 2.2028e-5, 'mape': 0.0074},
    'SMC': {'mse': 2.9915e-7, 'mae': 8.0668e-6, 'rmse': 9.4552e-6, 'mape': 0.0078},
}

# Sec. 5.3: neither controller shows creep on the ramp.
PAPER_RAMP_CREEP = {'PID': False, 'SMC': False}

# The headline: double ten met up to 15 Hz by the SMC and up to 13 Hz by the PID.
PAPER_DOUBLE_TEN_HZ = {'PID': 13.0, 'SMC': 15.0}

# Table 2: friction sample points (speed deg/s, friction torque N*m); the first is break-away.
PAPER_TABLE2 = (
    (0.0, 24.17), (0.027, 24.11), (0.058, 24.08), (0.092, 24.18), (0.11, 24.34),
    (0.2, 24.49), (0.415, 24.71), (0.562, 24.75), (0.854, 24.82), (1.0, 24.83),
)


def paper_family(controller):
    """Return ``'PID'`` or ``'SMC'`` for a controller kind (``None`` if the paper has none)."""
    kind = (controller or '').lower()
    if kind.startswith('pid'):
        return 'PID'
    if kind.startswith('smc'):
        return 'SMC'
    return None
