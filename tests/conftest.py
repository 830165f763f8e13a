import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

settings.register_profile("default", deadline=None, max_examples=80,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")

RADIUS = 0.02


def arcs_strategy(sections: int, max_theta: float = 2.5, allow_straight: bool = True):
    """(N, 3) rows (s, kappa, phi) with bending angle theta = kappa s up to max_theta."""
    s = st.floats(0.05, 0.25)
    if allow_straight:
        theta = st.one_of(st.just(0.0), st.floats(1e-12, 1e-6),
                          st.floats(0.0, max_theta, allow_subnormal=False))
    else:
        theta = st.floats(0.05, max_theta)
    phi = st.floats(-np.pi, np.pi)
    row = st.tuples(s, theta, phi).map(lambda r: (r[0], r[1] / r[0], r[2]))
    return st.lists(row, min_size=sections, max_size=sections).map(np.array)
