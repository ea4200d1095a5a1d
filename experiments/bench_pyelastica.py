"""Side by side with PyElastica 1.0 on the magnetic elastica cantilever, every figure in one run.

The paper's beam (L = 17.5 mm, E = 3 G = 909 kPa, density 2000 kg/m^3) magnetized along its
axis (100 kA/m) in a uniform field at 90 degrees to it, of load q = A M B L^2 / (E I) = 2. No
force acts on it, so its equilibrium is the closed-form elastica in both codes' rod models
(docs/model.md, "Reference solutions"; :func:`experiments.mesh_convergence.elastica_tip`). At
each element count it prints each code's tip error at equilibrium (fraction of L), and the wall
time and steps each takes to come within 0.1 % and 0.01 % of L of the exact tip, with their ratio:

* hmenv: one static solve (default options and symmetry, no path), the best of 15 timed
  batches per repeat; its steps are Newton iterations. Its error is its discretisation's: a
  solve to a tolerance of 1e-12 moves the tip by about 1e-15 L.
* PyElastica: its Cosserat rod, a disc of the beam's area (its rods are round; the field gives
  q = 2 with the disc's E I), clamped by ``OneEndFixedBC`` on node 0 and element 0, the magnetic
  torque V (M d3) x B of each element from its directors at every step
  (:class:`MagneticTorques`), PositionVerlet at :data:`TIME_STEP_FRACTION` of its largest stable
  time step (bisected in the run, :func:`stable_time_step`), ``AnalyticalLinearDamper`` with the
  uniform constant that settles fastest (:data:`DAMPING`; ``--tune`` scans it), the field on
  from the start. The tip is checked every :data:`CHECK_EVERY` steps over :data:`DURATION` s;
  the time to an accuracy is the wall time to the first check from which the error stays within
  it to the end, each stretch of CHECK_EVERY steps at its best of ``--repeats`` runs (a shared
  host's load swings within a run; hmenv's best batch, a few ms, is taken at its quietest).
* PyElastica's clamp holds element 0 whole, and an element's director is the tangent at its
  middle: a rod clamped at node 0 has its root's rotation half an element out, a first-order
  error (printed: 3 % of L at 20 elements). The rod here starts half an element behind the root
  (x = -h/2, h = L / (n - 1/2)), so that element 0's middle is the clamp: second order.

An accuracy finer than a code's discretisation at an element count is marked "not reached"; the
smallest count of ``--elements`` that reaches it is the one to compare at that accuracy.

    python -m experiments.bench_pyelastica [--elements 20 50] [--repeats 5]
    python -m experiments.bench_pyelastica --tune

Compilation is excluded (the runs before the timed ones compile both codes), and so is
PyElastica's set-up (building and finalizing the simulator). Absolute times depend on the
machine and on what else runs on it; ratios measured side by side in one run are robust to
that. Needs the ``bench`` extra (PyElastica).
"""

from __future__ import annotations

import argparse
import logging
import time

import elastica as ea
import numpy as np
from numba import njit

import hmenv
from experiments.bench_static import per_call
from experiments.cases import paper_beam
from experiments.mesh_convergence import elastica_tip
from hmenv.layout import P_AREA, P_EI2
from hmenv.physics.static import StaticOptions

#: The load q = A M B L^2 / (E I) and the field's angle to the beam's axis (rad).
Q, PHI = 2.0, np.pi / 2
#: A/m, along the beam's axis.
MAGNETIZATION = 100e3
#: kg/m^3, hmenv's default (the static solve does not use it).
DENSITY = 2000.0
#: Accuracies, fractions of L: the tip's distance to the exact elastica's.
ACCURACIES = (1e-3, 1e-4)
#: PyElastica's time step as a fraction of its largest stable one.
TIME_STEP_FRACTION = 0.95
#: 1/s, AnalyticalLinearDamper's uniform constant: the fastest to 0.1 % L at 20 elements and
#: to 0.01 % L at 50 of a ``--tune`` scan (50 to 200 1/s), twice the first bending mode's
#: angular frequency (62 rad/s): its critical damping.
DAMPING = 125.0
#: s of simulated time of a PyElastica run, about three times its time to 0.01 % L at 50
#: elements (the run prints how far the tip moves over its last tenth).
DURATION = 0.4
#: PyElastica steps between checks of the tip.
CHECK_EVERY = 10
#: Element counts of a run: each code is compared at its fastest count within an accuracy
#: (second order in the element length, 0.1 % L takes hmenv 12 elements and PyElastica 14,
#: 0.01 % L 35 and 40).
ELEMENTS = (10, 12, 14, 16, 20, 30, 35, 40, 50)
#: hmenv's settings for this problem, as PyElastica's damping and time step are its own
#: (``--tune-hmenv`` scans them): the whole field in one load increment (the path has no
#: limit point) and a Newton tolerance of 1e-4 rad (quadratic convergence: the tip is where
#: the default 1e-6 puts it, to the printed digits).
TUNED = StaticOptions(max_rotation_increment=np.pi, tolerance=1e-4)


def exact_tip():
    """(x_L/L, z_L/L) of the exact elastica at :data:`Q`, :data:`PHI`."""
    return np.array(elastica_tip(Q, PHI))


def hmenv_case(n):
    """(beam, design) of the cantilever on ``n`` elements."""
    beam = paper_beam(n)
    props = beam.element_properties()[0]
    b = Q * props[P_EI2] / (props[P_AREA] * MAGNETIZATION * beam.length**2)  # T
    mag = np.tile([MAGNETIZATION, 0.0, 0.0], (n, 1))
    return beam, hmenv.Design(mag, [[b * np.cos(PHI), 0.0, b * np.sin(PHI)]])


def hmenv_tip_error(n, options=None):
    """(tip error / L, Newton iterations) of the static solve on ``n`` elements under
    ``options`` (a StaticOptions; None: the defaults)."""
    beam, design = hmenv_case(n)
    result = hmenv.simulate(beam, design, options=options, record_path=False)
    tip = result.nodes[0, -1, [0, 2]] / beam.length
    return float(np.linalg.norm(tip - exact_tip())), int(result.iterations.sum())


def hmenv_time(n, repeats, options=None):
    """s per static solve on ``n`` elements under ``options``, through ``hmenv.simulate``
    as a user calls it: the best of ``repeats`` batches of 20."""
    beam, design = hmenv_case(n)
    hmenv.simulate(beam, design, options=options, record_path=False)  # compiled, prepared
    (seconds,) = per_call(
        (lambda: hmenv.simulate(beam, design, options=options, record_path=False), 20),
        batches=repeats,
    )
    return seconds


@njit(cache=True)
def _add_magnetic_torques(torques, directors, volume, field):
    """Add V (M d3) x B to each element's torque, in its material frame (PyElastica's):
    ``field`` is M B (3,) in N/m^2 in the lab frame, ``directors`` (3, 3, n) hold d1, d2, d3 as
    rows, ``volume`` (n,) m^3."""
    for k in range(volume.shape[0]):
        b1 = directors[0, 0, k] * field[0] + directors[0, 1, k] * field[1]
        b2 = directors[1, 0, k] * field[0] + directors[1, 1, k] * field[1]
        b1 += directors[0, 2, k] * field[2]
        b2 += directors[1, 2, k] * field[2]
        torques[0, k] -= volume[k] * b2  # d3 x (b1 d1 + b2 d2) = b1 d2 - b2 d1
        torques[1, k] += volume[k] * b1


class MagneticTorques(ea.NoForces):
    """The torque of a uniform field on a rod magnetized along its tangent d3, following each
    element's rotation. ``field``: M B (3,) in N/m^2 (A/m times T), lab frame."""

    def __init__(self, field):
        super().__init__()
        self.field = np.asarray(field, float)

    def apply_torques(self, system, time=0.0):
        _add_magnetic_torques(
            system.external_torques, system.director_collection, system.volume, self.field
        )


class _Simulator(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    pass


def pyelastica_case(n, time_step, damping=DAMPING, offset=True):
    """(simulator, rod) of the cantilever on ``n`` elements, finalized; ``offset``: the rod
    starts half an element behind the root (else at it, PyElastica's usual set-up)."""
    length, side = hmenv.paper.LENGTH, hmenv.paper.WIDTH
    young = hmenv.materials.young_modulus(hmenv.paper.SHEAR_MODULUS)
    h = length / (n - 0.5) if offset else length / n
    simulator = _Simulator()
    # PyElastica warns that the mass moment of inertia (kg m^2, about 1e-20) is small.
    logging.disable(logging.WARNING)
    rod = ea.CosseratRod.straight_rod(
        n,
        np.array([-0.5 * h if offset else 0.0, 0.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        n * h,
        side / np.sqrt(np.pi),
        DENSITY,
        youngs_modulus=float(young),
        shear_modulus=hmenv.paper.SHEAR_MODULUS,
    )
    logging.disable(logging.NOTSET)
    simulator.append(rod)
    simulator.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    b = Q * rod.bend_matrix[0, 0, 0] / (side**2 * MAGNETIZATION * length**2)
    field = MAGNETIZATION * b * np.array([np.cos(PHI), 0.0, np.sin(PHI)])
    simulator.add_forcing_to(rod).using(MagneticTorques, field=field)
    simulator.dampen(rod).using(
        ea.AnalyticalLinearDamper, uniform_damping_constant=damping, time_step=time_step
    )
    simulator.finalize()
    return simulator, rod


def pyelastica_run(n, time_step, duration=DURATION, damping=DAMPING, offset=True):
    """(wall s (k,), tip (x_L/L, z_L/L) (k, 2)) at every :data:`CHECK_EVERY`-th step of a run
    of ``duration`` s (of :func:`pyelastica_case`); both NaN from the first check where the tip
    is not finite."""
    simulator, rod = pyelastica_case(n, time_step, damping, offset)
    stepper = ea.PositionVerlet()
    checks = int(round(duration / time_step)) // CHECK_EVERY
    wall, tips = np.full(checks, np.nan), np.full((checks, 2), np.nan)
    t, t0 = np.float64(0.0), time.perf_counter()
    for k in range(checks):
        for _ in range(CHECK_EVERY):
            t = stepper.step(simulator, t, time_step)
        tip = rod.position_collection[[0, 2], -1] / hmenv.paper.LENGTH
        if not np.all(np.isfinite(tip)):
            break
        wall[k], tips[k] = time.perf_counter() - t0, tip
    return wall, tips


def tip_error(tips):
    """Distance (fraction of L) of each tip (k, 2) to the exact elastica's, (k,)."""
    return np.linalg.norm(tips - exact_tip(), axis=-1)


def stable_time_step(n, probe=0.02, bisections=7):
    """s, the largest PositionVerlet time step (to 1/2^bisections of the first bracket) at which
    a run of ``probe`` s keeps the tip within L of the exact one."""
    length = hmenv.paper.LENGTH / (n - 0.5)
    c = np.sqrt(float(hmenv.materials.young_modulus(hmenv.paper.SHEAR_MODULUS)) / DENSITY)
    low, high = 0.1 * length / c, 2.0 * length / c  # m / (m/s): the axial wave's crossing time
    for _ in range(bisections):
        mid = 0.5 * (low + high)
        if np.all(tip_error(pyelastica_run(n, mid, duration=probe)[1]) < 1.0):
            low = mid
        else:
            high = mid
    return low


def settled(error, bound):
    """Index of the first check from which ``error`` stays within ``bound``; None if it ends
    outside it."""
    outside = np.flatnonzero(~(error <= bound))
    if len(outside) == 0:
        return 0
    return None if outside[-1] == len(error) - 1 else int(outside[-1] + 1)


def tune(elements=(20, 50), dampings=(50.0, 75.0, 100.0, 110.0, 125.0, 140.0, 150.0, 200.0)):
    """Print PyElastica's steps to each accuracy on each element count at each damping (1/s)."""
    for n in elements:
        time_step = TIME_STEP_FRACTION * stable_time_step(n)
        print(f"{n} elements, time step {time_step:.3e} s")
        for damping in dampings:
            error = tip_error(pyelastica_run(n, time_step, damping=damping)[1])
            steps = [settled(error, a) for a in ACCURACIES]
            text = ["not reached" if s is None else f"{(s + 1) * CHECK_EVERY:6d}" for s in steps]
            print(
                f"  damping {damping:4.0f} 1/s: steps to "
                + ", ".join(f"{100 * a:g} % L {t}" for a, t in zip(ACCURACIES, text, strict=True))
                + f"; final error {error[-1]:.2e} L"
            )


def hmenv_tune(elements=(12, 20, 35, 50), increments=(0.25, 0.5, 1.0, np.pi),
               tolerances=(1e-6, 1e-4, 1e-3), repeats=10):  # fmt: skip
    """Print hmenv's tip error, Newton iterations and time per solve on each element count
    under each largest rotation increment (rad) and Newton tolerance."""
    for n in elements:
        print(f"{n} elements")
        for increment in increments:
            for tolerance in tolerances:
                options = StaticOptions(max_rotation_increment=increment, tolerance=tolerance)
                error, iterations = hmenv_tip_error(n, options)
                seconds = hmenv_time(n, repeats, options)
                print(
                    f"  max_rotation_increment {increment:.2f} rad, tolerance {tolerance:g}: "
                    f"tip error {error:.3e} L, {iterations} iterations, {1e6 * seconds:.1f} us"
                )


def _cheapest(rows, code, accuracy):
    """(elements, steps, s) of ``code``'s fastest run within ``accuracy`` over the element
    counts of ``rows`` ({(code, n): (error, {accuracy: (steps, s) or None})}), or None."""
    runs = [(n, *got[accuracy]) for (c, n), (_, got) in rows.items() if c == code and got[accuracy]]
    return min(runs, key=lambda run: run[2], default=None)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--elements", type=int, nargs="+", default=list(ELEMENTS))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tune", action="store_true", help="scan PyElastica's damping")
    parser.add_argument("--tune-hmenv", action="store_true", help="scan hmenv's options")
    args = parser.parse_args()
    if args.tune:
        tune()
        return
    if args.tune_hmenv:
        hmenv_tune()
        return
    print(
        f"the magnetic elastica cantilever, q = {Q:g}, field at {np.degrees(PHI):g} deg; "
        f"exact tip x/L, z/L = {exact_tip()[0]:.6f}, {exact_tip()[1]:.6f}"
    )
    settings = {"hmenv, default options": None, "hmenv, tuned options": TUNED}
    rows = {}  # (code, elements) -> (error at equilibrium, {accuracy: (steps, s) or None})
    for n in args.elements:
        solved = {code: hmenv_tip_error(n, options) for code, options in settings.items()}
        time_step = TIME_STEP_FRACTION * stable_time_step(n)
        h_times, p_walls = dict.fromkeys(settings, np.inf), []
        for _ in range(args.repeats):  # alternate the codes: a swing of the load hits all
            for code, options in settings.items():
                h_times[code] = min(h_times[code], hmenv_time(n, 15, options))
            wall, tips = pyelastica_run(n, time_step)
            p_walls.append(wall)
        # Each chunk of CHECK_EVERY steps at its best over the repeats, as hmenv's best batch.
        p_wall = np.cumsum(np.min(np.diff(p_walls, axis=1, prepend=0.0), axis=0))
        p_error = tip_error(tips)
        own = np.linalg.norm(tips - tips[-1], axis=-1)  # to its own equilibrium
        for code, (error, iterations) in solved.items():
            reached = {a: (iterations, h_times[code]) if error <= a else None for a in ACCURACIES}
            rows[(code, n)] = (error, reached)
        reached = {}
        for accuracy in ACCURACIES:
            k = settled(p_error, accuracy)
            reached[accuracy] = None if k is None else ((k + 1) * CHECK_EVERY, p_wall[k])
        rows[("PyElastica", n)] = (p_error[-1], reached)
        hm = "; ".join(
            f"{code.removeprefix('hmenv, ')}: {iterations} iterations, "
            f"{1e3 * h_times[code]:.3f} ms" for code, (_, iterations) in solved.items()
        )  # fmt: skip
        print(
            f"{n} elements: hmenv tip error {solved['hmenv, default options'][0]:.2e} L ({hm}); "
            f"PyElastica time step {time_step:.3e} s, tip error {p_error[-1]:.2e} L after "
            f"{DURATION:g} s ({len(p_error) * CHECK_EVERY} steps, {p_wall[-1]:.2f} s), "
            f"moving {own[-len(own) // 10]:.0e} L over the last tenth"
        )
        k = settled(own, 2e-3)
        print(
            f"  PyElastica within 0.2 % L of its own equilibrium after "
            f"{(k + 1) * CHECK_EVERY} steps, {1e3 * p_wall[k]:.0f} ms"
        )
        if n == args.elements[0]:
            at_root = tip_error(pyelastica_run(n, time_step, offset=False)[1])[-1]
            print(f"  PyElastica clamped at node 0 instead: tip error {at_root:.2e} L")
    codes = (*settings, "PyElastica")
    print("\nelements   " + "   ".join(f"{code:>32s}" for code in codes))
    for accuracy in ACCURACIES:
        print(f"within {100 * accuracy:g} % L (steps or iterations, time):")
        for n in args.elements:
            cells = []
            for code in codes:
                error, reached = rows[(code, n)]
                got = reached[accuracy]
                cells.append(
                    f"not reached ({error:.1e} L)" if got is None
                    else f"{got[0]}, {1e3 * got[1]:.3f} ms"
                )  # fmt: skip
            print(f"{n:8d}   " + "   ".join(f"{cell:>32s}" for cell in cells))
    print("\neach code at its fastest element count within the accuracy (equal accuracy):")
    for accuracy in ACCURACIES:
        best = {code: _cheapest(rows, code, accuracy) for code in codes}
        p = best["PyElastica"]
        parts = []
        for code in settings:
            h = best[code]
            if h and p:
                parts.append(f"{code} {h[0]} elements, {1e3 * h[2]:.3f} ms: {p[2] / h[2]:,.0f}x")
            else:
                parts.append(f"{code} not reached")
        p_text = "not reached" if p is None else f"{p[0]} elements, {p[2]:.3f} s"
        print(f"  {100 * accuracy:g} % L: PyElastica {p_text}; " + "; ".join(parts))


if __name__ == "__main__":
    main()
