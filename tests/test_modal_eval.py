"""The compiled single-frequency evaluation of a loop's modal form
(``launchctl.design.margins._modal_at``) gives the bits of numpy's own arithmetic: the root
bracketing of the margins compares the grid (array) evaluation with the refinement (scalar)
one, so the two must agree exactly, not to rounding."""

from __future__ import annotations

import numpy as np

from launchctl.design import margins as MG


def test_compiled_modal_sum_is_numpys_bit_for_bit():
    rng = np.random.default_rng(20261225)
    for _ in range(2000):
        n = int(rng.integers(1, 40))
        lam = (rng.standard_normal(n) * 10 ** rng.uniform(-3, 3, n)
               + 1j * rng.standard_normal(n) * 10 ** rng.uniform(-3, 3, n))
        res = rng.standard_normal(n) * 10 ** rng.uniform(-3, 3, n) + 1j * rng.standard_normal(n)
        d = complex(rng.standard_normal(), 0.0)
        grid = 1j * 10 ** np.sort(rng.uniform(-3, 3, 5))
        # the grid path of _eval: a (n, m) block summed along its rows (in order, per column)
        arr = d + np.sum(res[:, None] / (grid[None, :] - lam[:, None]), axis=0)
        for k, s in enumerate(grid.tolist()):
            ref = d + sum((res / (s - lam)).tolist())  # numpy's complex division, summed in order
            got = MG._modal_at(res, lam, d, s.real, s.imag)
            assert got == ref == complex(arr[k]), (n, got, ref, arr[k])


def test_at_a_pole_the_value_is_not_finite_and_eval_says_inf():
    import control as ct

    L = ct.ss([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]])
    lam, res, _, d = MG._modal(L)
    assert lam is not None
    v = MG._modal_at(res, lam, d, -1.0, 0.0)  # exactly at the pole -1
    assert not np.isfinite(v)
    assert complex(MG._eval(L, complex(-1.0, 0.0))) == complex(np.inf)
    # away from the poles the scalar and the array paths agree exactly
    w = np.array([0.1, 1.0, 10.0])
    grid = MG._eval(L, 1j * w)
    for k, wk in enumerate(w):
        assert complex(MG._eval(L, 1j * wk)) == complex(grid[k])
