"""
Friction identification: the seed's genetic algorithm (sec. 3.2) and a least-squares refinement.

The model is the continuous friction model of seed eq. 8 (:mod:`.friction`), whose argument is
the shaft speed in **deg/s** as in the seed. The data are ``(speed [deg/s], torque [N*m])``
pairs measured at constant speeds (seed eq. 9: ``T_f = dP * D_m``).

The genetic algorithm follows the seed's steps (sec. 3.2, Fig. 3) where the seed is explicit
and documents each choice where it is not:

* genes ``k1..k6``, real-coded, bounds from the data scale (:func:`gene_bounds`); the rates
  are coded as themselves by default (``rate_coding='log'`` codes ``log10 |k|``: measured, it
  lands the least squares in the best basin far less often, see ``docs/identification.md``);
* objective: the sum of squared torque errors over the points (seed eq. 10);
* fitness ``F = 1 / (J + eps)`` (positive, as the roulette of seed eq. 11 needs; the ratio of
  two fitnesses is the inverse ratio of their errors, so selection does not depend on the
  torque unit); ``eps`` only guards an exact fit;
* roulette-wheel selection with replacement (seed eq. 11);
* arithmetic (blend) crossover of consecutive parent pairs, per-gene blend weight uniform on
  [0, 1], with the probability ``P_c`` decreasing with the generation to a floor (seed eq. 12);
* non-uniform (Michalewicz) mutation of each gene with the probability ``P_m`` increasing with
  the generation to a cap (seed eq. 13): the step shrinks as the run proceeds, which is the
  "local search" the seed asks of mutation;
* elitism: the best ``elite`` individuals go to the next generation unchanged (the seed's step
  3: "individuals with high fitness to be inherited directly to the next generation");
* ``K`` independent runs (seeded ``numpy`` generators spawned from one seed) whose parameters
  are averaged, as the seed does, and the best single run kept beside the average.

Everything is vectorised over the population; :func:`run_ga_loop` is the same algorithm as a
plain per-individual loop (same random draws, same result), kept as the benchmark baseline.
"""

import dataclasses
from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any, Dict, Optional, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from .friction import friction_torque_deg, FrictionParams
from .paramspec import param, ParameterError, validate

#: gene bounds ``(lo, hi)``, one entry per gene
Bounds = Tuple[np.ndarray, np.ndarray]

__all__ = [
    'PARAM_NAMES',
    'METHODS',
    'PAPER_TABLE1',
    'LINEAR_GA',
    'GASettings',
    'ModelFit',
    'GARun',
    'IdentificationResult',
    'load_friction_csv',
    'prepare_points',
    'gene_bounds',
    'sse',
    'evaluate',
    'crossover_probability',
    'mutation_probability',
    'run_ga',
    'run_ga_loop',
    'ga_identify',
    'lsq_refine',
    'lsq_initial_guess',
    'identify',
]

PARAM_NAMES = ('k1', 'k2', 'k3', 'k4', 'k5', 'k6')
# the GA before issue 16 part 6 (linear genes, 1 / J roulette, one elite, rates down to
# 0.01 / q_hi): ga+lsq also starts from its runs (see identify)
LINEAR_GA: Dict[str, Any] = {'rate_coding': 'linear', 'amplitude_coding': 'linear',
                             'fitness': 'inverse', 'elite': 1, 'rate_floor': 0.01}
METHODS = ('ga', 'lsq', 'ga+lsq')
# The seed's identified model (Table 1); FrictionParams() defaults to it.
PAPER_TABLE1 = FrictionParams()
MIN_POINTS = len(PARAM_NAMES)


@dataclass(frozen=True)
class GASettings:
    """
    Settings of the genetic algorithm (seed sec. 3.2, Fig. 3).

    ``population``, ``generations``, ``pc0`` and ``pm0`` are the seed's (step 1); the seed
    gives neither the steps nor the floor and cap of eqs. 12 and 13: the defaults here take
    ``P_c`` from 0.9 to 0.6 and ``P_m`` from 0.1 to 0.25 over the first 75 generations.
    Nor does it give the gene coding or the fitness scaling: every gene is coded as the
    logarithm of its magnitude (the amplitudes of a fit span decades: Table 1 has k1 = 24
    N*m, the least-squares fit 0.85) and the roulette runs on log-scaled errors
    (``fitness``); docs/identification.md has the measurements behind both.
    """

    population: int = param(60, 'population size N (seed sec. 3.2, step 1); even', '-',
                            low=4, high=100000)
    generations: int = param(100, 'number of generations G (seed sec. 3.2, step 1)', '-',
                             low=1, high=100000)
    pc0: float = param(0.9, 'initial crossover probability P_c0 (seed eq. 12)', '-',
                       low=0.0, high=1.0)
    pc_step: float = param(0.004, 'crossover probability decrease per generation (seed eq. 12)',
                           '-', low=0.0, high=1.0)
    pc_min: float = param(0.6, 'crossover probability floor P_cmin (seed eq. 12)', '-',
                          low=0.0, high=1.0)
    pm0: float = param(0.1, 'initial per-gene mutation probability P_m0 (seed eq. 13)', '-',
                       low=0.0, high=1.0)
    pm_step: float = param(0.002, 'mutation probability increase per generation (seed eq. 13)',
                           '-', low=0.0, high=1.0)
    pm_max: float = param(0.25, 'mutation probability cap P_mmax (seed eq. 13)', '-',
                          low=0.0, high=1.0)
    elite: int = param(2, 'best individuals copied unchanged to the next generation', '-',
                       low=0, high=100000)
    mutation_shape: float = param(2.0, 'exponent b of the non-uniform mutation step', '-',
                                  low=0.0, high=100.0)
    amplitude_span: float = param(2.0, 'bound of k1 and k4, as a multiple of max |T|', '-',
                                  low=0.0, high=1e6, low_open=True)
    rate_span: float = param(20.0, 'bound of |k2|, |k3|, k5, as a multiple of 1 / min |qd|',
                             '-', low=0.0, high=1e6, low_open=True)
    rate_floor: float = param(0.5, 'lower bound of |k2|, |k3|, k5, as a multiple of '
                              '1 / max |qd|', '-', low=0.0, high=1e6, low_open=True)
    rate_coding: str = param('log', 'gene of a rate k2, k3, k5: k itself or log10 |k|', '-',
                             choices=('log', 'linear'))
    amplitude_coding: str = param('log', 'gene of k1, k4, k6: k itself or log10 k', '-',
                                  choices=('log', 'linear'))
    amplitude_floor: float = param(1e-4, 'lower bound of log-coded k1, k4, k6, as a fraction '
                                   'of their upper bound', '-', low=0.0, high=1.0,
                                   low_open=True)
    fitness: str = param('log', 'roulette fitness of an objective J: log (ln(J_max / J), '
                         'scaled) or inverse (1 / J)', '-', choices=('log', 'inverse'))

    def check(self, prefix: str = '') -> None:
        """Refuse combinations that the single-field ranges cannot express."""
        if self.population % 2:
            raise ParameterError(f'parameter {prefix + "population"!r} = {self.population!r} '
                                 'is not allowed: an even number (parents mate in pairs)')
        if self.elite >= self.population:
            raise ParameterError(f'parameter {prefix + "elite"!r} = {self.elite!r} is out of '
                                 f'range: allowed 0 <= value < population ({self.population})')
        if self.pc_min > self.pc0:
            raise ParameterError(f'parameter {prefix + "pc_min"!r} = {self.pc_min!r} is out '
                                 f'of range: allowed 0 <= value <= pc0 ({self.pc0:g})')
        if self.rate_floor >= self.rate_span:
            raise ParameterError(f'parameter {prefix + "rate_floor"!r} = {self.rate_floor!r} '
                                 'is out of range: allowed 0 < value < rate_span '
                                 f'({self.rate_span:g})')
        if self.pm_max < self.pm0:
            raise ParameterError(f'parameter {prefix + "pm_max"!r} = {self.pm_max!r} is out '
                                 f'of range: allowed pm0 ({self.pm0:g}) <= value <= 1')


@dataclass(frozen=True)
class ModelFit:
    """
    A friction model and how well it fits a set of points.

    Attributes
    ----------
    params : FrictionParams
        ``k1..k6`` of seed eq. 8 (speed in deg/s).
    rmse_nm : float
        Root-mean-square torque error over the points [N*m].
    max_abs_error_nm : float
        Largest absolute torque error [N*m].
    sse : float
        Sum of squared torque errors, the objective J of seed eq. 10 [N^2*m^2].

    """

    params: FrictionParams
    rmse_nm: float
    max_abs_error_nm: float
    sse: float

    def to_dict(self) -> dict:
        """Return a JSON-ready dict."""
        return {'params': _params_dict(self.params), 'rmse_nm': self.rmse_nm,
                'max_abs_error_nm': self.max_abs_error_nm, 'sse': self.sse}


@dataclass(frozen=True)
class GARun:
    """
    One run of the genetic algorithm.

    Attributes
    ----------
    fit : ModelFit
        The best individual found in the run and its fit.
    best_sse_history : numpy.ndarray
        Best objective J (seed eq. 10) found up to each generation, ``generations + 1``
        values (the initial population first).

    """

    fit: ModelFit
    best_sse_history: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class IdentificationResult:
    """
    The outcome of :func:`identify`.

    Attributes
    ----------
    params : FrictionParams
        The identified model (what the method returns; see ``method``).
    rmse_nm, max_abs_error_nm : float
        Its fit over the points used [N*m].
    method : str
        ``'ga'`` (the best run, or with ``ga_pick='mean'`` the parameters averaged over the
        runs as the seed does), ``'lsq'`` (least squares from :func:`lsq_initial_guess`) or
        ``'ga+lsq'`` (least squares started from the GA's averaged parameters and from each
        run's best, and from the average and the runs of the previous, linear-coded GA
        (:data:`LINEAR_GA`), within the wider bounds of the two; the lowest-error end point
        kept).
    runs : int
        Number of GA runs (0 for ``'lsq'``).
    n_points : int
        Number of points fitted.
    seed : int or None
        Seed of the GA runs.
    ga_pick : str
        Which GA result ``'ga'`` returns: ``'mean'`` or ``'best'``.
    ga_mean, ga_best : ModelFit or None
        The averaged GA parameters and the best single run, with their fits.
    ga_runs : tuple of GARun
        Every GA run.
    lsq : ModelFit or None
        The least-squares fit (for ``'lsq'`` and ``'ga+lsq'``).
    paper_table1 : ModelFit
        The seed's Table 1 model on the same points, for comparison.
    settings : GASettings
        GA settings used.
    bounds : tuple of numpy.ndarray
        Lower and upper gene bounds ``(lo, hi)`` used by the GA and the least squares.

    """

    params: FrictionParams
    rmse_nm: float
    max_abs_error_nm: float
    method: str
    runs: int
    n_points: int
    seed: Any
    ga_pick: str
    ga_mean: Optional[ModelFit]
    ga_best: Optional[ModelFit]
    ga_runs: tuple
    lsq: Optional[ModelFit]
    paper_table1: ModelFit
    settings: GASettings
    bounds: tuple = field(repr=False)

    def to_dict(self) -> dict:
        """Return a JSON-ready dict (keys ``params``, ``rmse_nm``, ... ``per_run``)."""
        lo, hi = self.bounds
        return {
            'params': _params_dict(self.params),
            'rmse_nm': self.rmse_nm,
            'max_abs_error_nm': self.max_abs_error_nm,
            'method': self.method,
            'runs': self.runs,
            'n_points': self.n_points,
            'seed': self.seed,
            'ga_pick': self.ga_pick,
            'ga_mean': self.ga_mean.to_dict() if self.ga_mean else None,
            'ga_best': self.ga_best.to_dict() if self.ga_best else None,
            'lsq': self.lsq.to_dict() if self.lsq else None,
            'paper_table1': self.paper_table1.to_dict(),
            'per_run': [r.fit.to_dict() for r in self.ga_runs],
            'bounds': {n: [float(a), float(b)] for n, a, b in zip(PARAM_NAMES, lo, hi)},
            'settings': {k: getattr(self.settings, k)
                         for k in self.settings.__dataclass_fields__},
        }


def _params_dict(fp):
    return {n: float(getattr(fp, n)) for n in PARAM_NAMES}


def _params(vector):
    return FrictionParams(*(float(v) for v in vector))


def load_friction_csv(path: Union[str, Path]) -> Tuple[np.ndarray, np.ndarray]:
    """
    Read ``(speed [deg/s], torque [N*m])`` pairs from a CSV file.

    Lines starting with ``#`` are comments; the first other line is the header
    ``velocity_deg_s,torque_nm``.

    Returns
    -------
    speed, torque : numpy.ndarray
        All rows, in file order (zero-speed rows included).

    Raises
    ------
    ParameterError
        The file cannot be read, has the wrong header, a malformed or non-finite row, or no rows.

    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"parameter 'csv' = {str(path)!r}: cannot read: {exc}") from None
    rows = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())
            if ln.strip() and not ln.lstrip().startswith('#')]
    expected = 'velocity_deg_s,torque_nm'
    if not rows or rows[0][1].replace(' ', '') != expected:
        got = rows[0][1] if rows else '(empty)'
        raise ParameterError(f"parameter 'csv' = {str(path)!r}: header must be "
                             f'{expected!r}, got {got!r}')
    speed, torque = [], []
    for lineno, line in rows[1:]:
        cells = line.split(',')
        try:
            if len(cells) != 2:
                raise ValueError
            q, t = float(cells[0]), float(cells[1])
        except ValueError:
            raise ParameterError(f"parameter 'csv' = {str(path)!r}: line {lineno} "
                                 f'{line!r} is not two numbers "speed,torque"') from None
        if not (math.isfinite(q) and math.isfinite(t)):
            raise ParameterError(f"parameter 'csv' = {str(path)!r}: line {lineno} "
                                 f'{line!r} is not finite')
        speed.append(q)
        torque.append(t)
    if not speed:
        raise ParameterError(f"parameter 'csv' = {str(path)!r}: no data rows")
    return np.array(speed), np.array(torque)


def prepare_points(speed: ArrayLike, torque: ArrayLike, include_zero: bool = False
                   ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Check ``(speed [deg/s], torque [N*m])`` arrays and select the points to fit.

    The zero-speed point of a friction experiment is the break-away torque; the odd-symmetric
    model of seed eq. 8 is 0 there, so it is dropped unless ``include_zero`` is true.

    Raises
    ------
    ParameterError
        Shapes differ, a value is not finite, or fewer than six points remain.

    """
    q = np.asarray(speed, dtype=float).ravel()
    t = np.asarray(torque, dtype=float).ravel()
    if q.shape != t.shape:
        raise ParameterError(f"parameter 'torque' has {t.size} values but 'speed' has "
                             f'{q.size}: allowed the same number')
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t))):
        raise ParameterError("parameters 'speed' and 'torque' must be finite numbers")
    if not include_zero:
        keep = q != 0.0
        q, t = q[keep], t[keep]
    if q.size < MIN_POINTS or not np.any(q != 0.0):
        raise ParameterError(
            f"parameter 'points' = {q.size} (after dropping zero speeds: "
            f'{not include_zero}) is out of range: allowed >= {MIN_POINTS} points with at '
            'least one non-zero speed (six parameters)')
    return q, t


def gene_bounds(speed: ArrayLike, torque: ArrayLike, settings: GASettings = GASettings()
                ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the gene bounds ``(lo, hi)`` for ``k1..k6``, from the data scale.

    With ``T = max |torque|``, ``q_lo`` and ``q_hi`` the smallest and largest non-zero
    ``|speed|`` [deg/s]:

    * ``k1, k4`` in ``[0, amplitude_span * T]`` (amplitudes; Table 1: both about T);
    * ``k2, k3`` in ``[-rate_span / q_lo, -rate_floor / q_hi]``: the seed's Table 1 has both
      negative, and with ``k1 >= 0`` this half-space holds every shape (the sign pair
      ``(-k2, -k3)`` only flips the sign of ``k1``); ``k5`` in
      ``[rate_floor / q_hi, rate_span / q_lo]`` (``(k4, k5) -> (-k4, -k5)`` is the same
      model). Above ``rate_span / q_lo`` a tanh is saturated at every point, below
      ``rate_floor / q_hi`` it is linear at every point: such rates cannot be told apart from
      the bounds;
    * ``k6`` in ``[0, T / q_hi]``: the viscous term alone is at most the largest torque at the
      highest speed.

    """
    q = np.abs(np.asarray(speed, dtype=float))
    q = q[q > 0]
    t_scale = float(np.max(np.abs(torque)))
    if t_scale == 0.0:
        t_scale = 1.0
    amp = settings.amplitude_span * t_scale
    rate = settings.rate_span / float(q.min())
    floor = settings.rate_floor / float(q.max())
    visc = t_scale / float(q.max())
    lo = np.array([0.0, -rate, -rate, 0.0, floor, 0.0])
    hi = np.array([amp, -floor, -floor, amp, rate, visc])
    return lo, hi


_RATES = np.array([False, True, True, False, True, False])
# the sign of every gene inside the bounds of gene_bounds
_SIGN = np.array([1.0, -1.0, -1.0, 1.0, 1.0, 1.0])


def _log_genes(settings):
    """Return the mask of the genes coded as ``log10 |k|``."""
    return np.where(_RATES, settings.rate_coding == 'log', settings.amplitude_coding == 'log')


def _gene_space(bounds, settings):
    """
    Return the GA's gene bounds: ``log10 |k|`` for the log-coded genes.

    A log-coded amplitude (k1, k4, k6, lower bound 0) starts at ``amplitude_floor`` times
    its upper bound.
    """
    lo, hi = (np.array(b, dtype=float) for b in bounds)
    logs = _log_genes(settings)
    if not logs.any():
        return lo, hi
    mag = np.sort(np.abs(np.vstack([lo, hi])), axis=0)
    amp = ~_RATES
    mag[0, amp] = np.maximum(mag[0, amp], settings.amplitude_floor * mag[1, amp])
    if np.any(mag[0, logs] <= 0.0):
        raise ParameterError("parameter 'rate_coding' = 'log' needs rate bounds that "
                             'exclude 0: allowed rate_floor > 0')
    lo[logs], hi[logs] = np.log10(mag[0, logs]), np.log10(mag[1, logs])
    return lo, hi


def _decode(genes, settings):
    """Map genes (``(..., 6)``) to ``k1..k6``."""
    logs = _log_genes(settings)
    if not logs.any():
        return genes
    k = np.array(genes, dtype=float)
    k[..., logs] = _SIGN[logs] * 10.0 ** k[..., logs]
    return k


def sse(params: ArrayLike, speed: ArrayLike, torque: ArrayLike) -> np.ndarray:
    """
    Return the objective J of seed eq. 10: the sum of squared torque errors [N^2*m^2].

    ``params`` is ``(6,)`` for one model or ``(N, 6)`` for a population (result ``(N,)``).
    """
    p = np.asarray(params, dtype=float)
    k = p.T[..., None] if p.ndim == 2 else p
    model = friction_torque_deg(np.asarray(speed, dtype=float), *k)
    err = model - torque
    # seed eq. 10
    return (err * err).sum(axis=-1)


def evaluate(params: Any, speed: ArrayLike, torque: ArrayLike) -> 'ModelFit':
    """Return the :class:`ModelFit` of ``params`` (FrictionParams or 6 values) on the points."""
    fp = params if isinstance(params, FrictionParams) else _params(params)
    vec = fp.as_array()
    err = friction_torque_deg(np.asarray(speed, dtype=float), *vec) - torque
    return ModelFit(fp, float(np.sqrt(np.mean(err * err))), float(np.max(np.abs(err))),
                    float((err * err).sum()))


def crossover_probability(t: int, settings: GASettings = GASettings()) -> float:
    """Return P_c at generation ``t`` (seed eq. 12)."""
    # seed eq. 12
    return max(settings.pc0 - settings.pc_step * t, settings.pc_min)


def mutation_probability(t: int, settings: GASettings = GASettings()) -> float:
    """Return P_m at generation ``t`` (seed eq. 13)."""
    # seed eq. 13
    return min(settings.pm0 + settings.pm_step * t, settings.pm_max)


def _draws(rng, n):
    """Draw every random number of one generation, in a fixed order (shared by both codes)."""
    return {
        'select': rng.random(n),
        'cross': rng.random(n // 2),
        'blend': rng.random((n // 2, len(PARAM_NAMES))),
        'mutate': rng.random((n, len(PARAM_NAMES))),
        'direction': rng.random((n, len(PARAM_NAMES))),
        'step': rng.random((n, len(PARAM_NAMES))),
    }


def _fitness_eps(speed, torque):
    return 1e-12 * len(speed) * max(float(np.max(np.abs(torque))), 1.0) ** 2


def _fitness(j, eps, settings):
    """
    Return the roulette fitness of the objectives ``j`` (seed eq. 11 takes ``F_i / sum F``).

    ``'inverse'``: ``F = 1 / (J + eps)``. ``'log'`` (default): ``F = ln((J_max + eps) /
    (J + eps)) + 1e-12``, a scaling window on ``ln J``: an individual's share grows with the
    decades its error is below the generation's worst, so that neither a few lucky
    individuals of a random start (errors spread over 5 decades) take the whole wheel, nor
    does a converged population (errors within a few %) lose its selection pressure. The
    worst individual gets (almost) no share; equal errors give a uniform wheel.
    """
    if settings.fitness == 'inverse':
        return 1.0 / (j + eps)
    return np.log((np.max(j) + eps) / (j + eps)) + 1e-12


def run_ga(speed: ArrayLike, torque: ArrayLike, rng: np.random.Generator,
           settings: GASettings = GASettings(), bounds: Optional[Bounds] = None) -> 'GARun':
    """
    Run the genetic algorithm once, vectorised over the population.

    Parameters
    ----------
    speed, torque : numpy.ndarray
        Points to fit [deg/s], [N*m] (see :func:`prepare_points`).
    rng : numpy.random.Generator
        Source of every random number of the run.
    settings : GASettings
        Population, generations, eqs. 12 and 13 schedules, elitism, bounds' spans.
    bounds : tuple of numpy.ndarray, optional
        ``(lo, hi)``; default :func:`gene_bounds`.

    Returns
    -------
    GARun
        The best individual ever evaluated in the run.

    """
    validate(settings)
    q = np.asarray(speed, dtype=float)
    tq = np.asarray(torque, dtype=float)
    bounds = bounds if bounds is not None else gene_bounds(q, tq, settings)
    lo, hi = _gene_space(bounds, settings)
    n, g, ne = settings.population, settings.generations, settings.elite
    eps = _fitness_eps(q, tq)
    pop = lo + (hi - lo) * rng.random((n, len(PARAM_NAMES)))
    best_x, best_j = None, math.inf
    history = np.empty(g + 1)
    for t in range(g + 1):
        k = _decode(pop, settings)
        j = sse(k, q, tq)
        i = int(np.argmin(j))
        if j[i] < best_j:
            best_j, best_x = float(j[i]), k[i].copy()
        history[t] = best_j
        if t == g:
            break
        d = _draws(rng, n)
        elites = pop[np.argsort(j, kind='stable')[:ne]]
        # roulette wheel, seed eq. 11: P_i = F_i / sum F
        cum = np.cumsum(_fitness(j, eps, settings))
        idx = np.minimum(np.searchsorted(cum, d['select'] * cum[-1], side='right'), n - 1)
        p1, p2 = pop[idx[0::2]], pop[idx[1::2]]
        cross = (d['cross'] < crossover_probability(t, settings))[:, None]
        a = d['blend']
        c1 = np.where(cross, a * p1 + (1.0 - a) * p2, p1)
        c2 = np.where(cross, a * p2 + (1.0 - a) * p1, p2)
        kids = np.empty_like(pop)
        kids[0::2], kids[1::2] = c1, c2
        shrink = (1.0 - t / g) ** settings.mutation_shape
        delta = 1.0 - d['step'] ** shrink
        moved = np.where(d['direction'] < 0.5, kids + (hi - kids) * delta,
                         kids - (kids - lo) * delta)
        kids = np.where(d['mutate'] < mutation_probability(t, settings), moved, kids)
        kids[:ne] = elites
        pop = kids
    return GARun(evaluate(best_x, q, tq), history)


def run_ga_loop(speed: ArrayLike, torque: ArrayLike, rng: np.random.Generator,
                settings: GASettings = GASettings(), bounds: Optional[Bounds] = None
                ) -> 'GARun':
    """
    Run the same genetic algorithm as :func:`run_ga` as a plain per-individual loop.

    Same random draws in the same order, same arithmetic per individual, hence the same
    result; kept as the baseline of ``benchmarks/ga_speed.py``.
    """
    validate(settings)
    q = np.asarray(speed, dtype=float)
    tq = np.asarray(torque, dtype=float)
    bounds = bounds if bounds is not None else gene_bounds(q, tq, settings)
    lo, hi = _gene_space(bounds, settings)
    n, g, ne = settings.population, settings.generations, settings.elite
    eps = _fitness_eps(q, tq)
    pop = lo + (hi - lo) * rng.random((n, len(PARAM_NAMES)))
    pop = [pop[i] for i in range(n)]
    best_x, best_j = None, math.inf
    history = np.empty(g + 1)
    for t in range(g + 1):
        decoded = [_decode(x, settings) for x in pop]
        j = [float(sse(x, q, tq)) for x in decoded]
        for i in range(n):
            if j[i] < best_j:
                best_j, best_x = j[i], decoded[i].copy()
        history[t] = best_j
        if t == g:
            break
        d = _draws(rng, n)
        order = sorted(range(n), key=lambda i: j[i])
        elites = [pop[i].copy() for i in order[:ne]]
        cum, acc = [], 0.0
        fit = _fitness(np.array(j), eps, settings)
        for i in range(n):
            # seed eq. 11
            acc += fit[i]
            cum.append(acc)
        parents = []
        for r in d['select']:
            target = r * cum[-1]
            k = 0
            while k < n - 1 and cum[k] <= target:
                k += 1
            parents.append(pop[k])
        pc = crossover_probability(t, settings)
        pm = mutation_probability(t, settings)
        shrink = (1.0 - t / g) ** settings.mutation_shape
        kids = []
        for m in range(n // 2):
            p1, p2 = parents[2 * m], parents[2 * m + 1]
            if d['cross'][m] < pc:
                a = d['blend'][m]
                kids += [a * p1 + (1.0 - a) * p2, a * p2 + (1.0 - a) * p1]
            else:
                kids += [p1.copy(), p2.copy()]
        for i in range(n):
            delta = 1.0 - d['step'][i] ** shrink
            up = kids[i] + (hi - kids[i]) * delta
            down = kids[i] - (kids[i] - lo) * delta
            moved = np.where(d['direction'][i] < 0.5, up, down)
            kids[i] = np.where(d['mutate'][i] < pm, moved, kids[i])
        for i in range(ne):
            kids[i] = elites[i]
        pop = kids
    return GARun(evaluate(best_x, q, tq), history)


def ga_identify(speed: ArrayLike, torque: ArrayLike, runs: int = 10, seed: int = 0,
                settings: GASettings = GASettings(), bounds: Optional[Bounds] = None,
                loop: bool = False) -> Tuple['ModelFit', 'ModelFit', Tuple['GARun', ...]]:
    """
    Run the GA ``runs`` times and average the parameters, as the seed does (sec. 3.2).

    Each run gets its own generator, spawned from ``numpy.random.SeedSequence(seed)``, so a
    run's result depends only on ``seed`` and its index.

    Returns
    -------
    mean : ModelFit
        The element-wise average of the runs' parameters, evaluated on the points.
    best : ModelFit
        The best single run.
    per_run : tuple of GARun
        Every run.

    """
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ParameterError(f"parameter 'runs' = {runs!r} is out of range: allowed an "
                             'integer >= 1')
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ParameterError(f"parameter 'seed' = {seed!r} is out of range: allowed an "
                             'integer >= 0')
    q = np.asarray(speed, dtype=float)
    tq = np.asarray(torque, dtype=float)
    bounds = bounds if bounds is not None else gene_bounds(q, tq, settings)
    run = run_ga_loop if loop else run_ga
    children = np.random.SeedSequence(seed).spawn(runs)
    per_run = tuple(run(q, tq, np.random.default_rng(c), settings, bounds) for c in children)
    mean = evaluate(np.mean([r.fit.params.as_array() for r in per_run], axis=0), q, tq)
    best = min((r.fit for r in per_run), key=lambda f: f.sse)
    return mean, best, per_run


def lsq_initial_guess(speed: ArrayLike, torque: ArrayLike) -> np.ndarray:
    """
    Return a start for least squares without a GA, from the data scale.

    ``k1`` the torque at the slowest point (the low-speed level, where the Stribeck term
    dominates), ``k4`` the torque at the fastest point, ``k2 = -1 / q_hi``,
    ``k3 = -5 / q_lo``, ``k5 = 1 / q_lo`` and ``k6 = 0`` (``q_lo``, ``q_hi``: smallest and
    largest non-zero ``|speed|``).
    """
    q = np.abs(np.asarray(speed, dtype=float))
    t = np.abs(np.asarray(torque, dtype=float))
    moving = q > 0
    q, t = q[moving], t[moving]
    q_lo, q_hi = float(q.min()), float(q.max())
    return np.array([t[np.argmin(q)], -1.0 / q_hi, -5.0 / q_lo, t[np.argmax(q)],
                     1.0 / q_lo, 0.0])


def lsq_refine(speed: ArrayLike, torque: ArrayLike, x0: ArrayLike, bounds: Bounds
               ) -> 'ModelFit':
    """
    Minimise seed eq. 10 by bounded least squares (scipy ``trf``) from ``x0``.

    ``x0`` is clipped into ``bounds``; the result stays inside them (the signs of
    :func:`gene_bounds`).
    """
    q = np.asarray(speed, dtype=float)
    tq = np.asarray(torque, dtype=float)
    lo, hi = bounds
    x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)

    def residual(x):
        return friction_torque_deg(q, *x) - tq

    def jacobian(x):
        # derivatives of seed eq. 8 with respect to k1..k6 (sech^2 = 1 - tanh^2)
        k1, k2, k3, k4, k5, _ = x
        t2, t3, t5 = np.tanh(k2 * q), np.tanh(k3 * q), np.tanh(k5 * q)
        return np.column_stack([t2 - t3, k1 * q * (1.0 - t2 * t2), -k1 * q * (1.0 - t3 * t3),
                                t5, k4 * q * (1.0 - t5 * t5), q])

    sol = least_squares(residual, x0, jac=jacobian, bounds=(lo, hi), method='trf',
                        x_scale='jac', ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=2000)
    return evaluate(sol.x, q, tq)


def identify(speed: ArrayLike, torque: ArrayLike, method: str = 'ga+lsq', runs: int = 10,
             seed: int = 0, settings: GASettings = GASettings(), include_zero: bool = False,
             ga_pick: str = 'best') -> 'IdentificationResult':
    """
    Identify ``k1..k6`` of seed eq. 8 from ``(speed [deg/s], torque [N*m])`` arrays.

    Parameters
    ----------
    speed, torque : array_like
        Constant-speed friction points, speed in deg/s as in the seed.
    method : str
        ``'ga'``, ``'lsq'`` or ``'ga+lsq'`` (see :class:`IdentificationResult`).
    runs : int
        GA runs (seed sec. 3.2: repeated; the best is kept unless ``ga_pick='mean'``).
    seed : int
        Seed of the runs' generators.
    settings : GASettings
        GA settings.
    include_zero : bool
        Keep zero-speed points (break-away values; the model is 0 there).
    ga_pick : str
        ``'best'`` (the best run, default) or ``'mean'`` (the seed's element-wise average of
        the runs' parameters, which is not a fit of anything: docs/identification.md) as
        the ``'ga'`` result.

    Returns
    -------
    IdentificationResult

    """
    if method not in METHODS:
        raise ParameterError(f"parameter 'method' = {method!r} is not allowed: one of "
                             + ', '.join(repr(m) for m in METHODS))
    if ga_pick not in ('mean', 'best'):
        raise ParameterError(f"parameter 'ga_pick' = {ga_pick!r} is not allowed: one of "
                             "'mean', 'best'")
    validate(settings)
    q, tq = prepare_points(speed, torque, include_zero)
    bounds = gene_bounds(q, tq, settings)
    ga_mean: Optional[ModelFit] = None
    ga_best: Optional[ModelFit] = None
    lsq: Optional[ModelFit] = None
    ga_runs: Tuple[GARun, ...] = ()
    if method in ('ga', 'ga+lsq'):
        ga_mean, ga_best, ga_runs = ga_identify(q, tq, runs, seed, settings, bounds)
    if method == 'lsq':
        lsq = lsq_refine(q, tq, lsq_initial_guess(q, tq), bounds)
    elif method == 'ga+lsq':
        assert ga_mean is not None
        starts = [ga_mean.params.as_array()] + [r.fit.params.as_array() for r in ga_runs]
        if settings.amplitude_coding == 'log':
            # log-coded genes favour small amplitudes (Table 2's best fits); the narrow basin
            # of large, nearly cancelling k1 and k4 (Table 1's shape, visible in data down
            # to 0.002 deg/s or with the viscous part subtracted) is found more often by the
            # linear GA: start from both, within the wider of the two bounds
            linear = dataclasses.replace(settings, **LINEAR_GA)  # type: ignore[arg-type]
            lin_bounds = gene_bounds(q, tq, linear)
            bounds = (np.minimum(bounds[0], lin_bounds[0]), np.maximum(bounds[1], lin_bounds[1]))
            mean, _, lin_runs = ga_identify(q, tq, runs, seed, linear, lin_bounds)
            starts += [mean.params.as_array()] + [r.fit.params.as_array() for r in lin_runs]
        lsq = min((lsq_refine(q, tq, x0, bounds) for x0 in starts), key=lambda f: f.sse)
    if method == 'ga':
        chosen = ga_mean if ga_pick == 'mean' else ga_best
    else:
        chosen = lsq
    assert chosen is not None
    return IdentificationResult(
        params=chosen.params, rmse_nm=chosen.rmse_nm,
        max_abs_error_nm=chosen.max_abs_error_nm, method=method,
        runs=len(ga_runs), n_points=int(q.size), seed=seed if ga_runs else None,
        ga_pick=ga_pick, ga_mean=ga_mean, ga_best=ga_best, ga_runs=ga_runs, lsq=lsq,
        paper_table1=evaluate(PAPER_TABLE1, q, tq), settings=settings, bounds=bounds)
