"""Source template of the extended model's batched RK4 kernel (element laws left open).

:mod:`bayescrash.model.solvers.kernel_cache` writes this file's text, followed by the
definitions of ``front_law``, ``link_law`` and ``rail_law`` composed from a model's force
hooks, into
one generated module per combination of extensions, so that numba can cache the compiled
kernel on disk. As a module of its own it is the kernel with every law the identity
(the paper's linear elements, and no rail element). See docs/solvers.md#nonlinear-integrator.
"""

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _identity_law(fs, fd, x, v, h, p, commit):  # pragma: no cover - jit
    return fs, fd


front_law = _identity_law
link_law = _identity_law
rail_law = _identity_law


@numba.njit(cache=True, inline="always")
def accelerations(x1, x2, v1, v2, h, p, inv_m1, inv_m2, commit):  # pragma: no cover - jit
    """Accelerations of m1 and m2 and the force the barrier feels at one state.

    Element 1 joins the barrier to m1, element 2 m1 to m2, element 3 (the rails,
    zero unless an extension adds a rail hook) the barrier to m2.
    """
    fs1, fd1 = front_law(p[0] * x1, p[2] * v1, x1, v1, h, p, commit)
    d, w = x2 - x1, v2 - v1
    fs2, fd2 = link_law(p[1] * d, p[3] * w, d, w, h, p, commit)
    fs3, fd3 = rail_law(0.0, 0.0, x2, v2, h, p, commit)
    f1 = fs1 + fd1
    f2 = fs2 + fd2
    f3 = fs3 + fd3
    return (f2 - f1) * inv_m1, -(f2 + f3) * inv_m2, f1 + f3


@numba.njit(cache=True, inline="always")
def rk4_step(x1, x2, v1, v2, a1, a2, h, p, im1, im2, dt):  # pragma: no cover - jit
    """One RK4 step from (x, v) with the first stage's accelerations (a1, a2) given."""
    hdt = 0.5 * dt
    bx1, bx2 = v1 + hdt * a1, v2 + hdt * a2
    b1, b2, _ = accelerations(x1 + hdt * v1, x2 + hdt * v2, bx1, bx2, h, p, im1, im2, False)
    cx1, cx2 = v1 + hdt * b1, v2 + hdt * b2
    c1, c2, _ = accelerations(x1 + hdt * bx1, x2 + hdt * bx2, cx1, cx2, h, p, im1, im2, False)
    dx1, dx2 = v1 + dt * c1, v2 + dt * c2
    d1, d2, _ = accelerations(x1 + dt * cx1, x2 + dt * cx2, dx1, dx2, h, p, im1, im2, False)
    sixth = dt / 6.0
    return (
        x1 + sixth * (v1 + 2.0 * bx1 + 2.0 * cx1 + dx1),
        x2 + sixth * (v2 + 2.0 * bx2 + 2.0 * cx2 + dx2),
        v1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
        v2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
    )


@numba.njit(cache=True)
def kernel(
    theta,
    m1,
    m2,
    v0,
    h_init,
    times,
    dt_out,
    t_contact,
    n0_all,
    t_first_all,
    n_sub,
    codes,
    out,
    h_out,
    vcg_min,
):  # pragma: no cover - jit
    """Integrate every parameter set; see simulate_extended for the arguments."""
    n_sets = theta.shape[0]
    n_samples = times.shape[0]
    n_out = codes.shape[0]
    vals = np.empty(7)
    for s in range(n_sets):
        p = theta[s]
        h = h_init.copy()
        im1, im2 = 1.0 / m1[s], 1.0 / m2[s]
        n0, t_first = n0_all[s], t_first_all[s]
        for n in range(n0):
            for j in range(n_out):
                c = codes[j]
                pre = v0[s] * (times[n] - t_contact[s])
                out[j, s, n] = pre if c < 2 else (v0[s] if c < 4 else 0.0)
        x1, x2, v1, v2 = 0.0, 0.0, v0[s], v0[s]
        # the evaluation at each accepted state commits history variables and
        # serves as the next step's first stage and as the output sample
        a1, a2, f1 = accelerations(x1, x2, v1, v2, h, p, im1, im2, True)
        vmin = v0[s]
        ns = n_sub[s]
        steps0 = math.ceil(t_first / (dt_out / ns) - 1e-9) if t_first > 0 else 0
        for n in range(n0, n_samples):
            nsteps = steps0 if n == n0 else ns
            dt = (t_first / steps0 if steps0 > 0 else 0.0) if n == n0 else dt_out / ns
            for _ in range(nsteps):
                x1, x2, v1, v2 = rk4_step(x1, x2, v1, v2, a1, a2, h, p, im1, im2, dt)
                a1, a2, f1 = accelerations(x1, x2, v1, v2, h, p, im1, im2, True)
            vals[0], vals[1], vals[2], vals[3] = x1, x2, v1, v2
            vals[4], vals[5], vals[6] = a1, a2, f1
            for j in range(n_out):
                out[j, s, n] = vals[codes[j]]
            vmin = min(vmin, (m1[s] * v1 + m2[s] * v2) / (m1[s] + m2[s]))
        h_out[s, :] = h
        vcg_min[s] = vmin
