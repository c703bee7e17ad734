"""The single solve compiled: the run from rest to the target as one call into C.

IDAS is the general engine (time windows, brownouts, folds, marches, sensitivities),
but each of its steps costs about 3 us through CasADi, and the solves' hundreds of
steps made a single solve no faster than a scipy script of the same physics.  For
the ordinary run (the drive starts, moves the target quantity up to its target,
and nothing folds) the same DAE is integrated here by Dormand-Prince 5(4) in a
small C loop (compiled/loop.c) around the CasADi-generated Newton steps and right-hand side, the
algebraic loop solved at every stage by Newton's method: about 1.5 us a step, and
at rtol 1e-10 closer to the exact time than IDAS at 1e-8 (5e-11 against 6e-9 on the
bundled models).  The library is built once per model structure with gcc and kept
in the on-disk cache (compiled/build.py); parameters are inputs, so any values reuse it.

The caller (transient.Simulator) uses the answer only where it can vouch for it
(see Simulator._native): otherwise, or without a C compiler, the run goes to IDAS.
"""
from __future__ import annotations

import ctypes
import importlib.resources
import os

import casadi as ca
import numpy as np

from ...mechanism import Mechanism
from ..algebra import along_the_loop, newton_steps
from ..evaluate import Evaluator
from ..rounding import rounding_noise
from ..idas.integrators import ABSTOL_FRACTION, FIGURE_NEWTON_STEPS, FigureParts
from ..extremes.search import CONVERGED, FIGURES, HIDDEN, RETRIES, SAME_ROOT, SEARCH
from . import automata_table
from .build import RUN_LEVEL, STUDIES_LEVEL, shared_library

RTOL = 1e-10            # per step: lands 5e-11 from the exact time on the bundled models
# ABSTOL_FRACTION (idas/integrators.py's, one figure for both engines): of rtol, on the largest size
# each state has had, as the IDAS windows' on the scaled states.
FLOOR = 1e-12           # of each state's scale: the least size its absolute tolerance is taken of
MAX_STEPS = 5_000       # attempts, 2-8 ms; more, and IDAS takes the run over
STIFF = 3_000           # the run's expected length in time constants past which it is left to IDAS:
                        # an explicit method's steps are held to a few time constants (a 4000:1 arm
                        # took 20,000 of them), an implicit one's are not
NEWTON = 1              # Newton steps a call of the Newton function (_newton)
ROUNDS = 8              # calls at most a stage, until Newton's last step is under CONVERGED
# CONVERGED (Newton's last step, relative to z, at which z is solved) is extremes/search.py's.
JUMP = 0.1              # the most a stage's z may move from the stage before's, relative (compiled/loop.c)
FIRST_STEP = 1e-6       # of the time scale; the step control grows it fivefold a step
T_MAX = 1e6             # time scales: a run that has not got there by then stalls short of it

_REAL = ctypes.POINTER(ctypes.c_double)


def _dense(f: ca.Function, cse: bool = False) -> ca.Function:
    """f with every input and output dense (``cse``: its common subexpressions merged again)."""
    args = [ca.SX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
    return ca.Function(f.name(), args, [ca.densify(o) for o in f.call(args)], {"cse": cse})


def _load(source: str, beside: dict[str, str], build: bool, hybrid: bool = False, studies: bool = False):
    """The library of the model's ``source`` and the generic files ``beside`` it, loaded
    (every entry point there: ``studies``, the sweep's and the sensitivities' too), or None:
    IDAS runs.  (A damaged file never gets here: shared_library checks its content's hash.)"""
    library = shared_library(source, "everycalc_native", build, beside, STUDIES_LEVEL if studies else RUN_LEVEL)
    if library is None:
        return None
    try:
        lib = ctypes.CDLL(str(library))
        lib.ec_solve, lib.ec_solve_run, lib.ec_extremes, lib.ec_model  # noqa: B018
        if studies:
            lib.ec_solve_sens, lib.ec_sweep_run  # noqa: B018
        if hybrid:
            lib.ec_solve_hybrid  # noqa: B018
        return lib
    except (OSError, AttributeError):
        return None


def enabled() -> bool:
    """EVERYCALC_NATIVE=0 sends every run to IDAS (the tests of the IDAS path use it)."""
    return os.environ.get("EVERYCALC_NATIVE", "1") != "0"


def _generic_sources(hybrid: bool = False, studies: bool = False) -> dict[str, str]:
    """The files the model's unit includes: loop.c, peaks.c and their headers beside this module (and sweep.c
    for the studies' unit), and the Dormand-Prince header the FMUs use too (fmu/src, shipped as
    everycalc.fmu_sources); for a mechanism with automata, hybrid_loop.c (with hybrid_switch.h, hybrid_guess.h and hybrid_locate.h) and
    the FMU's automata.h as well."""
    from ...fmu.codegen import source_files  # here: the FMU package is not loaded for a run otherwise
    here = importlib.resources.files(__package__)
    fmu = source_files() / "src"
    loops = (("sweep.c",) if studies else ()) + ("loop.c", "loop.h", "loop_work.h", "peaks.c") + (
        ("hybrid_loop.c", "hybrid_switch.h", "hybrid_guess.h", "hybrid_locate.h") if hybrid else ())
    return {name: here.joinpath(name).read_text() for name in loops} | {
        name: (fmu / name).read_text() for name in ("dopri5.h",) + (("automata.h",) if hybrid else ())}


def _buffers(nx: int, nz: int, ny: int, runs: int = 1):
    """The arrays the samples of ``runs`` runs go to (t, x, z, y: MAX_STEPS + 2 samples a run,
    as ec_solve keeps at most; a sweep's lanes share them in equal parts), and ec_solve's
    arguments for them: their pointers, then their capacities."""
    cap = runs * (MAX_STEPS + 2)
    arrays = (np.empty(cap), np.empty((cap, nx)), np.empty((cap, max(nz, 1))), np.empty((cap, ny)))
    return arrays, [a.ctypes.data_as(_REAL) for a in arrays] + [ctypes.c_long(a.size) for a in arrays]


class NativeRuns:
    """The compiled run of one mechanism; ``available`` False where it could not be built.

    Two libraries, each built once per model structure: the run's (the loop, its peak search,
    the hybrid loop where there are automata), and the studies' (all of that, and a sweep of
    runs (sweep.c) and the run with its sensitivities), built where a study first needs it
    (``studies``, or ``study_library``).  A single solve then compiles about half the code
    (the sweep's start figures and the sensitivities' functions are as large as the run's)."""

    def __init__(self, mech: Mechanism, ev: Evaluator, figure_parts: FigureParts, build: bool = True,
                 studies: bool = False):
        """``figure_parts``: Integrators.figure_parts, the pieces of the point solve of the
        search for peaks in speed (extremes/search.py), composed here (_slopes) from the run's
        Newton function; ``studies``: load the studies' library at once (a sweep)."""
        self.mech, self.ev, dae = mech, ev, mech.dae
        self._figure_parts = figure_parts
        self.nx, self.nz, self.ny = len(dae.x), len(dae.z), len(ev.OUTPUTS)
        self._lib, self._studies, self._build, self.stage_size = None, None, build, 0
        # The loop follows one target; a mechanism with several goes to IDAS (simulate/several.py),
        # but with modes: the hybrid loop follows every target (SEVERAL: several_compiled.py's).
        lib = self._library(studies) if len(mech.roles.targets) == 1 or (self.SEVERAL and mech.automata) else None
        if lib is not None:
            self._run_model = lib.ec_model(0)  # loop.h EcModel
            self._lib = lib
            if studies:
                self._studies = lib
            self._sens_buffers = None
            self._buffers = _buffers(self.nx, self.nz, self.ny)
            self._t, self._x, self._z, self._y = self._buffers[0]
            self._n = ctypes.c_int()
            self._out = self._buffers[1]

    def _library(self, studies: bool):
        """The run's library (or the studies'), loaded with its entry points' signatures."""
        hybrid = bool(self.mech.automata)
        lib = _load(self._source(studies), _generic_sources(hybrid, studies), self._build, hybrid, studies)
        if lib is None:
            return None
        lib.ec_model.restype = ctypes.c_void_p
        lib.ec_model.argtypes = [ctypes.c_int]
        # p, x0, z0, floor; i_target, i_speed; target, rtol, h0, t_max; max_steps;
        # ts, xs, zs, ys; their capacities; n.  ec_solve_run and ec_solve_sens: loop.c's loop
        # specialised to the run and to the run with its sensitivities; ec_solve: the same loop
        # for the EcModel given first (tests/integration/test_compiled_loop_bounds.py).
        solve_args = ([_REAL] * 4 + [ctypes.c_int] * 2 + [ctypes.c_double] * 4 + [ctypes.c_int] + [_REAL] * 4
                      + [ctypes.c_long] * 4 + [ctypes.POINTER(ctypes.c_int)])
        solves = ((lib.ec_solve_run, []), (lib.ec_solve, [ctypes.c_void_p])) + (
            ((lib.ec_solve_sens, []),) if studies else ())
        for solve, first in solves:
            solve.restype, solve.argtypes = ctypes.c_int, first + solve_args
        # model; p, n; v, y, z, rates; duration; best, its length
        lib.ec_extremes.restype = ctypes.c_int
        lib.ec_extremes.argtypes = ([ctypes.c_void_p, _REAL, ctypes.c_int] + [_REAL] * 4
                                    + [ctypes.c_double, _REAL, ctypes.c_int])
        return lib

    SEVERAL = False   # a mechanism with several targets gets no library (SeveralRuns: for its hybrid run)

    def study_library(self):
        """The studies' library (the sweep's ec_sweep_run, the sensitivities' ec_solve_sens),
        built on first need (from the cache where it is there), or None where it cannot be
        (no compiler, or not in the cache and this runs on cached libraries only)."""
        if self._studies is None and self._lib is not None:
            self._studies = self._library(True) or False
        return self._studies or None

    @property
    def available(self) -> bool:
        return self._lib is not None

    def _newton(self, n_all: int | None = None) -> ca.Function:
        """(x, z guess, p) -> (z after NEWTON steps, the last step relative to z); x the model's
        states, or ``n_all`` numbers of which they are the first (the run with its sensitivities)."""
        dae = self.mech.dae
        x, zg, p = ca.SX.sym("x", n_all or self.nx), ca.SX.sym("z", self.nz), ca.SX.sym("p", len(dae.p))
        z, step = newton_steps(dae, x[:self.nx], zg, p, NEWTON)
        return ca.Function("sens_newton_step" if n_all else "newton_step", [x, zg, p], [z, step])

    def _ode(self) -> ca.Function:
        """(x, z, p) -> dx/dt, at z once Newton's steps have settled."""
        dae = self.mech.dae
        x, z, p = ca.SX.sym("x", self.nx), ca.SX.sym("z", self.nz), ca.SX.sym("p", len(dae.p))
        return ca.Function("ode_rates", [x, z, p], [ca.Function("ode", [dae.xs, dae.zs, dae.ps], [dae.odes])(x, z, p)])

    def _stage(self, newton: ca.Function, ode: ca.Function) -> ca.Function:
        """(x, z guess, p) -> (z1 after one call of ``newton``, its step, z2 after a second from
        z1, its step, dx/dt at z2): a stage's usual course in one call (loop.c rates), the same
        operations on the same values as the three calls, so the same numbers, with what
        depends on x and p alone computed once (common subexpressions merged)."""
        x, zg, p = newton.sx_in()
        z1, step1 = newton.call([x, zg, p])
        z2, step2 = newton.call([x, z1, p])
        return ca.Function("stage_course", [x, zg, p], [z1, step1, z2, step2, ode.call([x, z2, p])[0]], {"cse": True})

    def _slopes(self, newton: ca.Function) -> ca.Function:
        """Integrators.figure_slopes for the C: the same FIGURE_NEWTON_STEPS steps as calls of
        the run's one-step ``newton`` (NEWTON is 1), then the figures, so the generated code holds
        the step once, not unrolled four times beside it (a third of a unit's lines, of gcc's
        time): the same operations on the same values, the same numbers."""
        assert NEWTON == 1, "figure_slopes takes FIGURE_NEWTON_STEPS steps: calls of a one-step newton"
        parts, dae = self._figure_parts, self.mech.dae
        v, zg, p = ca.MX.sym("v"), ca.MX.sym("z", self.nz), ca.MX.sym("p", len(dae.p))
        x, z = parts.state_at(v), zg
        step = ca.MX(0)
        for _ in range(FIGURE_NEWTON_STEPS if self.nz else 0):
            z, step = newton(x, z, p)
        y, dy = _dense(parts.figures, cse=True)(x, z, p)
        return ca.Function("slopes", [v, zg, p], [y, dy, z, step])

    def _outputs(self) -> ca.Function:
        """(x, z, p) -> the outputs (Evaluator.OUTPUTS), at the accepted points only."""
        dae = self.mech.dae
        x, z, p = ca.SX.sym("x", self.nx), ca.SX.sym("z", self.nz), ca.SX.sym("p", len(dae.p))
        return ca.Function("outputs", [x, z, p], [self.ev.outputs_fn(x, z, p)])

    def _rest(self) -> ca.Function:
        """(x, z, p) -> [the outputs; their rates d/dt; the free speed; the resolution of z; the
        acceleration's rounding]: start.Prober's figures at rest, for a sweep's points (sweep.c)."""
        dae, ev = self.mech.dae, self.ev
        args = [dae.xs, dae.zs, dae.ps]
        eps = np.finfo(float).eps
        accel = dae.odes[ev.i_speed]
        accel_noise = rounding_noise(ca.Function("accel", args, [accel]))(*args) * eps
        if dae.z:  # as start.Prober: rounding of the residuals, through g_z^-1 onto z, and onto the acceleration
            noise = rounding_noise(ca.Function("alg", args, [dae.algs]))(*args) * eps
            spread = ca.fabs(ca.inv(ca.jacobian(dae.algs, dae.zs)))
            resolution = ca.mtimes(spread, noise)
            accel_noise = accel_noise + ca.mtimes(ca.fabs(ca.jacobian(accel, dae.zs)), ca.mtimes(spread, noise))
        else:
            resolution = ca.SX(0, 1)
        return ca.Function("rest_figures", args, [ca.vertcat(ev.output_exprs, ev.output_rates,
                                                             self.mech.free_speed_expr, resolution, accel_noise)])

    def _accel_slope(self) -> ca.Function:
        """(x, z, p) -> da/dv, z following v through the loop (steady_state._accel_slope)."""
        dae = self.mech.dae
        return ca.Function("accel_slope", [dae.xs, dae.zs, dae.ps],
                           [along_the_loop(dae, dae.odes[self.ev.i_speed], dae.xs)[:, self.ev.i_speed]])

    def _sens_ode(self, ode: ca.Function) -> ca.Function:
        """The right-hand side of the run with its sensitivities: x_all = [x; vec(S)], S = dx/dp
        (nx by n_p), -> d(x_all)/dt, where
            dS/dt = (f_x + f_z dz/dx) S + (f_p + f_z dz/dp),  dz/d. = -g_z^-1 g_.
        (z following (x, p) through 0 = alg: the implicit function theorem), the
        forward sensitivity equations, stepped with the motion."""
        dae, nx, n_p = self.mech.dae, self.nx, len(self.mech.dae.p)
        f_x, f_p = along_the_loop(dae, dae.odes, dae.xs), along_the_loop(dae, dae.odes, dae.ps)
        rates = ca.Function("sens_rates", [dae.xs, dae.zs, dae.ps], [f_x, f_p])
        xa, z, p = ca.SX.sym("x", nx * (1 + n_p)), ca.SX.sym("z", self.nz), ca.SX.sym("p", n_p)
        A, B = rates(xa[:nx], z, p)
        S = ca.reshape(xa[nx:], nx, n_p)
        return ca.Function("sens_ode_rates", [xa, z, p], [ca.vertcat(ode(xa[:nx], z, p), ca.vec(A @ S + B))])

    def _source(self, studies: bool = False) -> str:
        """The model's translation unit: CasADi's code of its functions, and the EcModels
        (loop.h) that hand them to loop.c, with the settings from the Python constants: the
        run's (``studies`` False), or with the sweep's start figures and the run with its
        sensitivities as well."""
        n_all = self.nx * (1 + len(self.mech.dae.p))
        # Dense outputs: generated code writes a sparse output's nonzeros only, and the C reads
        # vectors whole (a sensitivity that is zero by structure came back as stale memory).
        ode, newton = self._ode(), self._newton()
        extra = [self._newton(n_all), self._sens_ode(ode), self._rest(), self._accel_slope()] if studies else []
        stage = _dense(self._stage(newton, ode), cse=True)
        self.stage_size = stage.n_instructions()   # batch/runs.py: how many points a sweep runs side by side
        # Common subexpressions merged in every function (the same operations on the same values,
        # computed once: the same numbers, ~10% less code to compile).
        newton_c = _dense(newton, cse=True)
        slopes = self._slopes(newton_c)   # calls newton_c: its code is there once
        functions = [newton_c] + [_dense(f, cse=True) for f in [ode, self._outputs()] + extra] + [slopes, stage]
        gen = ca.CodeGenerator("stage.c", {"with_header": False})
        if self.mech.automata:  # hybrid_loop.c's indicators, beside the model's other functions
            functions += [automata_table.indicators(self.mech.dae, self.mech.automata, "hybrid_indicators"),
                          automata_table.indicator_rates(self.mech.dae, self.mech.automata, "hybrid_rates")]
        for f in functions:
            gen.add(f)
        rows = [Evaluator.OUTPUTS.index(name) for name in FIGURES]
        settings = (f"{{{ROUNDS}, {CONVERGED!r}, {JUMP!r}, {ABSTOL_FRACTION!r}, {SEARCH}, {RETRIES}, "
                    f"{SAME_ROOT!r}, {HIDDEN!r}}}")
        kinds = ((self.nx, "", "stage_course, stage_course_work"),) + (((n_all, "sens_", "0, 0"),) if studies else ())
        models = [f"{{{n}, {self.nz}, {self.ny}, {{{', '.join(map(str, rows))}}}, {pre}newton_step, {pre}ode_rates, "
                  f"outputs, slopes, {pre}newton_step_work, {pre}ode_rates_work, outputs_work, slopes_work, {settings}, "
                  f"{stage}}}"
                  for n, pre, stage in kinds]
        unit = (gen.dump() + '\n#include "loop.h"\n\n'
                f"_Static_assert({len(FIGURES)} == EC_FIGURES, \"the figures searched: extremes/search.py FIGURES\");\n"
                f"_Static_assert({slopes.size1_out(0)} == EC_FIGURES, \"one slope a figure\");\n"
                + "".join(f"_Static_assert({r} < {self.ny}, \"a figure's row among the outputs\");\n" for r in rows)
                + f"_Static_assert(EC_BUS_FIGURE == {FIGURES.index('bus_voltage')}, "
                  "\"loop.c takes figure EC_BUS_FIGURE negated: the bus\");\n"
                f"static const EcModel MODELS[{len(models)}] = {{\n    " + ",\n    ".join(models) + "};\n")
        if studies:
            unit += (f"static const EcStart START = {{{2 * self.ny + 2 + self.nz}, rest_figures, accel_slope, "
                     "rest_figures_work, accel_slope_work};\n\n"
                     "/* The loop, written once (loop.c, which sweep.c includes), specialised below to this model's\n"
                     " * run, its run with the sensitivities and a sweep of runs: the EcModels are constants here. */\n"
                     '#include "sweep.c"\n#include "peaks.c"\n\n'
                     "EC_SPECIALISED(ec_solve_run, &MODELS[0])\nEC_SPECIALISED(ec_solve_sens, &MODELS[1])\n"
                     "EC_SWEEP_SPECIALISED(ec_sweep_run, &MODELS[0], &START)\n\n"
                     "/* The model's run (0) or its run with the sensitivities (1), for ec_extremes and ec_solve. */\n"
                     "const EcModel* ec_model(int sensitivities) { return &MODELS[sensitivities != 0]; }\n")
        else:
            unit += ("\n/* The loop, written once (loop.c), specialised below to this model's run: the EcModel is\n"
                     " * a constant here. */\n"
                     '#include "loop.c"\n#include "peaks.c"\n\n'
                     "EC_SPECIALISED(ec_solve_run, &MODELS[0])\n\n"
                     "/* The model's run, for ec_extremes and ec_solve (its sensitivities: the studies' library). */\n"
                     "const EcModel* ec_model(int sensitivities) { return sensitivities ? 0 : &MODELS[0]; }\n")
        return unit + self._hybrid_source()

    def _hybrid_source(self) -> str:
        """For a mechanism with automata: their table and indicator function, and the hybrid
        run (hybrid_loop.c) specialised to the model; nothing for one without."""
        if not self.mech.automata:
            return ""
        dae = self.mech.dae
        return ("\n/* The modes switched at events (hybrid.py): automata.h's table; the indicators above. */\n"
                '#include "hybrid_loop.c"\n'
                + automata_table.table_c(dae, self.mech.automata, "AUTOMATA")
                + f"static const EcHybrid HYBRID = {{&AUTOMATA, {len(dae.p)}, hybrid_indicators, "
                  "hybrid_indicators_work, hybrid_rates, hybrid_rates_work};\n"
                "EC_HYBRID_SPECIALISED(ec_solve_hybrid, &MODELS[0], &HYBRID)\n")

    def __call__(self, p, x0, z0, scale, i_target: int, target: float, t_char: float):
        """(code, t, X, Z, Y) of the run from (x0, z0) at rest: code 0 where the target
        is reached (its sample last), else why not (compiled/loop.c's codes)."""
        code = self._step(self._lib.ec_solve_run, self._buffers, self._n, p, x0, z0,
                          FLOOR * np.asarray(scale[:self.nx], dtype=float), i_target, target, t_char)
        n = self._n.value
        return (code, self._t[:n].copy(), self._x[:n].T.copy(), self._z[:n, :self.nz].T.copy(),
                self._y[:n].T.copy())

    def _step(self, solve, buffers, n, p, x0, z0, floor, i_target: int, target: float, t_char: float) -> int:
        """One call of the loop (ec_solve_run or ec_solve_sens) into ``buffers`` (_buffers: the
        arrays, and their pointers and capacities, passed for the loop to check)."""
        args = [np.ascontiguousarray(a, dtype=float) for a in (p, x0, z0 if self.nz else np.zeros(1), floor)]
        return solve(*(a.ctypes.data_as(_REAL) for a in args), i_target, self.ev.i_speed, target, RTOL,
                     FIRST_STEP * t_char, T_MAX * t_char, MAX_STEPS, *buffers[1], ctypes.byref(n))

    def extremes(self, p, rates, duration: float) -> np.ndarray | None:
        """[largest |motor current|, largest |supply current|, -lowest bus] over the last
        run's samples and between them (peaks.extremes_in_speed, in C: its brackets, and
        extremes/search.py's search in each), or None where the search gives up (the caller
        then leaves the run to IDAS).  ``rates``: d/dt of the three at rest."""
        n = self._n.value
        return self._extremes(p, n, np.ascontiguousarray(self._x[:n, self.ev.i_speed]), self._out[3], self._out[2],
                              rates, duration)

    def extremes_of(self, p, v, z, y, rates, duration: float) -> np.ndarray | None:
        """``extremes`` over given samples, C-contiguous (the speeds v; z and y a row a sample): a
        stretch of one set of modes of a run with modes (hybrid_run.py), at its parameters p."""
        return self._extremes(p, len(v), v, y.ctypes.data_as(_REAL), z.ctypes.data_as(_REAL), rates, duration)

    def _extremes(self, p, n: int, v, y, z, rates, duration: float) -> np.ndarray | None:
        best = np.empty(len(FIGURES))
        r = np.ascontiguousarray(rates, dtype=float)
        pp = np.ascontiguousarray(p, dtype=float)
        code = self._lib.ec_extremes(self._run_model, pp.ctypes.data_as(_REAL), n, v.ctypes.data_as(_REAL),
                                     y, z, r.ctypes.data_as(_REAL), duration, best.ctypes.data_as(_REAL), best.size)
        return None if code else best

    def sensitivities(self, p, x0, z0, scale, i_target: int, target: float, t_char: float):
        """(code, the end state x, its sensitivities dx/dp there (nx by n_p), the outputs
        there) of the run from (x0, z0) at rest, the sensitivity equations stepped with
        it (their error measured with the states', so the steps differ a little from the
        run's own: the crossing moves by ~1e-10)."""
        lib = self.study_library()
        if lib is None:  # the studies' library cannot be had here: IDAS's sensitivities (derivatives.py)
            return -1, None, None, None, None
        n_p = len(self.mech.dae.p)
        n_all = self.nx * (1 + n_p)
        if self._sens_buffers is None:
            self._sens_buffers = _buffers(n_all, self.nz, self.ny)
        t, x, z, y = self._sens_buffers[0]
        # The sensitivities' errors measured like the states' (the steps then differ from the
        # run's a little: its time moves by ~1e-10), absolutely against the size dx_i/dp_j has
        # where p_j matters, x_i / p_j (per unit of p_j where it is zero): a component that
        # stays at rounding (a parameter the motion hardly feels) must not hold the steps up.
        x_scale = np.asarray(scale[:self.nx], dtype=float)
        size = np.abs(np.asarray(p, dtype=float))
        size[size == 0] = 1.0
        floor = np.concatenate([FLOOR * x_scale, (x_scale[:, None] / size[None, :]).T.ravel()])
        xa = np.concatenate([np.asarray(x0, dtype=float), np.zeros(self.nx * n_p)])  # x0 does not depend on p
        n = ctypes.c_int()  # its own count: extremes() reads the run's
        code = self._step(lib.ec_solve_sens, self._sens_buffers, n, p, xa, z0, floor, i_target, target, t_char)
        last = n.value - 1
        end = x[last]
        return code, t[last], end[:self.nx].copy(), end[self.nx:].reshape(n_p, self.nx).T.copy(), y[last].copy()
